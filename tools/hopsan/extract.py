#!/usr/bin/env python3
"""Extracts two of Hopsan's validation cases into crates/madrc/tests/data/hopsan/.

Hopsan (https://github.com/Hopsan/hopsan, GPL-3) ships reference results of its models
(`.hvd`, comma-separated, first column time) next to a configuration (`.hvc`) naming the model
and the variable of each column. This script reads them from a Hopsan checkout or bare clone,
with the parameters of the model (`.hmf`) that madrc's tests reproduce, and writes:

- `hydraulic_43_valve.csv`: Models/Component Test Validations/Hydraulic43ValveTest, a 4/3
  servo valve (all four edges underlapped by 0.1 mm) between fixed pressures (P 20 MPa, A and B
  10 MPa, T 0.1 MPa) with its spool ramped from -1 mm to +1 mm over 1 s: the flows at A, B, P, T.
- `position_servo.csv`: Models/Example Models Validations/Position Servo, a PI position loop on
  a 4/3 servo valve, symmetric cylinder and 100 kg mass, fed by a fixed-displacement pump and a
  relief valve: a step from 0.2 m to 0.7 m at 1 s.

Usage: tools/hopsan/extract.py HOPSAN_REPO [COMMIT]  (a work tree or a bare clone)
"""
import pathlib
import subprocess
import sys
import xml.etree.ElementTree as ET

OUT = pathlib.Path(__file__).resolve().parents[2] / "crates/madrc/tests/data/hopsan"


def show(repo, commit, path):
    return subprocess.run(
        ["git", "-C", repo, "show", f"{commit}:{path}"], check=True, capture_output=True, text=True
    ).stdout


def columns(hvc_text):
    """Column index of each variable named in an .hvc."""
    root = ET.fromstring(hvc_text)
    return {v.get("name"): int(v.find("column").text) for v in root.iter("variable")}


def parameters(hmf_text, component):
    root = ET.fromstring(hmf_text)
    for c in root.iter("component"):
        if c.get("name") == component:
            return {p.get("name"): p.get("value") for p in c.iter("parameter")}
    raise KeyError(component)


def rows(hvd_text):
    out = []
    for line in hvd_text.splitlines():
        if line.strip():
            out.append([float(x) for x in line.split(",")])
    return out


def write(name, header, comment, data):
    OUT.mkdir(parents=True, exist_ok=True)
    with open(OUT / name, "w") as f:
        for c in comment:
            f.write(f"# {c}\n")
        f.write(",".join(header) + "\n")
        for r in data:
            f.write(",".join(repr(x) for x in r) + "\n")


def main():
    repo = sys.argv[1]
    commit = sys.argv[2] if len(sys.argv) > 2 else "HEAD"
    sha = subprocess.run(
        ["git", "-C", repo, "rev-parse", commit], check=True, capture_output=True, text=True
    ).stdout.strip()
    src = f"Hopsan/hopsan at {sha}"

    d = "Models/Component Test Validations/"
    cols = columns(show(repo, commit, d + "Hydraulic43ValveTest.hvc"))
    data = rows(show(repo, commit, d + "Hydraulic43ValveTest.hvd"))
    model = show(repo, commit, "Models/Component Test/HydraulicComponent Test/Hydraulic43ValveTest.hmf")
    valve = parameters(model, "4_3_Servo_Valve")
    pick = [cols[f"Hydraulic43ValveTest$Flow_Sensor{s}#out#Value"] for s in ["", "_1", "_2", "_3"]]
    write(
        "hydraulic_43_valve.csv",
        ["t [s]", "q_a [m^3/s]", "q_b [m^3/s]", "q_p [m^3/s]", "q_t [m^3/s]"],
        [
            f"{src}: {d}Hydraulic43ValveTest.hvd (tools/hopsan/extract.py)",
            "valve: " + ", ".join(f"{k}={valve[k]}" for k in
                                  ["C_q#Value", "rho#Value", "d#Value", "x_pa#Value", "x_vmax#Value", "omega_h", "delta_h"]),
        ],
        [[r[0]] + [r[i] for i in pick] for r in data],
    )

    d = "Models/Example Models Validations/"
    cols = columns(show(repo, commit, d + "Position Servo.hvc"))
    data = rows(show(repo, commit, d + "Position Servo.hvd"))
    model = show(repo, commit, "Models/Example Models/Position Servo.hmf")
    notes = []
    for comp, keys in [
        ("4_3_Servo_Valve", ["C_q#Value", "rho#Value", "d#Value", "x_pa#Value", "x_vmax#Value", "omega_h", "delta_h"]),
        ("Cylinder_C", ["A_1#Value", "A_2#Value", "s_l#Value", "V_1#Value", "V_2#Value", "Beta_e#Value", "c_leak#Value"]),
        ("Mass", ["m", "B#Value", "x_min#Value", "x_max#Value"]),
        ("Translational_Spring", ["k#Value"]),
        ("Q_type_Fixed_Displacement_Pump_1", ["n_p#Value", "D_p#Value"]),
        ("Pressure_Relief_Valve", ["p_max#Value", "tao#Value", "k_cs", "k_cf", "q_nom"]),
        ("Hydraulic_Volume_Multi_Port", ["V#Value", "Beta_e#Value"]),
        ("GainP", ["k#Value"]),
        ("GainI", ["k#Value"]),
        ("Step", ["y_0#Value", "y_A#Value", "t_step#Value"]),
        ("Tank_C", ["p"]),
    ]:
        p = parameters(model, comp)
        notes.append(f"{comp}: " + ", ".join(f"{k}={p[k]}" for k in keys))
    pick = [cols["Position_Sensor#out#Value"], cols["Step#out#Value"], cols["4_3_Servo_Valve#xv#Value"]]
    write(
        "position_servo.csv",
        ["t [s]", "x [m]", "x_ref [m]", "x_v [m]"],
        [f"{src}: {d}Position Servo.hvd (tools/hopsan/extract.py)"] + notes,
        [[r[0]] + [r[i] for i in pick] for r in data],
    )


if __name__ == "__main__":
    main()
