"""Figure 6 of the paper from Python: the EHA tracking eq. (57) under the modified ADRC, with the
tracking error and the command below. Usage: python figure6.py [OUT.png]

The test suite runs this script (an example script rather than a notebook: nbclient would start
a Jupyter kernel and add its packages to every CI run for the same check).
"""
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import madrc  # noqa: E402

out = sys.argv[1] if len(sys.argv) > 1 else "figure6.png"
r = madrc.simulate(madrc.Scenario.paper())
fig, ax = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
ax[0].plot(r.t, r.y_ref * 1e3, "k--", lw=1, label="y* (eq. 57)")
ax[0].plot(r.t, r.y * 1e3, "C0", lw=1, label="y")
ax[0].set_ylabel("position [mm]")
ax[0].legend(loc="upper right")
ax[1].plot(r.t, r.e * 1e6, "C3", lw=0.8)
ax[1].set_ylabel("e = y - y* [um]")
ax[2].plot(r.t, r.u, "C2", lw=0.8)
ax[2].set_ylabel("u [V]")
ax[2].set_xlabel("t [s]")
ax[0].set_title(
    f"madrc: paper scenario, rms error {r.summary['rms_error'] * 1e6:.3f} um, "
    f"max |u| {r.summary['max_abs_u']:.3f} V"
)
fig.tight_layout()
fig.savefig(out, dpi=110)
print(f"rms_error {r.summary['rms_error']:.6e} m; figure in {out}")
