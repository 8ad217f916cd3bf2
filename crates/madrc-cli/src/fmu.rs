//! `madrc fmu`: the scenario's controller or plant as an FMI 2.0 or 3.0 co-simulation FMU.

use crate::{load, print, Failure};
use madrc_fmu::description::{FmiVersion, Kind};
use std::path::{Path, PathBuf};

/// The FMU binary: `$MADRC_FMU_BINARY`, or `libmadrc_fmu.so` beside this executable.
fn binary() -> Result<(PathBuf, Vec<u8>), Failure> {
    let path = match std::env::var_os("MADRC_FMU_BINARY") {
        Some(p) => PathBuf::from(p),
        None => std::env::current_exe()
            .map_err(|e| Failure::Run(e.into()))?
            .with_file_name("libmadrc_fmu.so"),
    };
    let bytes = std::fs::read(&path).map_err(|e| {
        Failure::Input(anyhow::anyhow!(
            "the FMU binary {}: cannot read ({e}); build it with `cargo build --release -p madrc-fmu` \
             (it is put beside madrc) or name it in MADRC_FMU_BINARY",
            path.display()
        ))
    })?;
    Ok((path, bytes))
}

/// Writes `bytes` to `out` whole or not at all (staged, then renamed).
fn write_file(out: &Path, bytes: &[u8]) -> Result<(), Failure> {
    let dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let file = out.file_name().and_then(|f| f.to_str()).ok_or_else(|| {
        Failure::Input(anyhow::anyhow!(
            "--out `{}`: allowed a file path",
            out.display()
        ))
    })?;
    let mut st = madrc::io::output::Staged::new(dir).map_err(|e| Failure::Run(e.into()))?;
    st.write(file, bytes).map_err(|e| Failure::Run(e.into()))?;
    st.commit().map_err(|e| Failure::Run(e.into()))?;
    Ok(())
}

pub(crate) fn run(path: Option<&Path>, plant: bool, fmi: &str, out: &Path) -> Result<(), Failure> {
    let version = FmiVersion::parse(fmi)
        .ok_or_else(|| Failure::Input(anyhow::anyhow!("--fmi `{fmi}`: allowed 2 or 3")))?;
    crate::check_out_file(out)?;
    let (name, scenario, model) = load(path)?;
    let kind = if plant { Kind::Plant } else { Kind::Controller };
    madrc_fmu::instance::check_supported(kind, &model, &scenario)
        .map_err(|e| Failure::Input(anyhow::anyhow!("{name}: {e}")))?;
    let (_, so) = binary()?;
    let bytes = madrc_fmu::package::fmu_bytes(kind, version, &scenario, &name, &model, &so)
        .map_err(|e| Failure::Run(e.into()))?;
    write_file(out, &bytes)?;
    let noise =
        model.settings.measurement.noise_std > 0.0 || model.settings.measurement.quantization > 0.0;
    print(&format!(
        "{name}: {} FMU (FMI {} co-simulation, {}) in {}{}\n",
        kind.name(),
        version.name(),
        version.platform(),
        out.display(),
        if noise {
            "; note: [measurement] noise and quantisation are not inside the FMU (the master's sensor model adds them)"
        } else {
            ""
        }
    ))
    .map_err(|e| Failure::Run(e.into()))
}

/// `madrc fmu --ssp FILE`: the loop as an SSP 1.0 file (see [`madrc_fmu::ssp`]).
pub(crate) fn run_ssp(path: Option<&Path>, fmi: &str, out: &Path) -> Result<(), Failure> {
    use madrc_fmu::description::{variables, Causality};
    use madrc_fmu::ssp::{self, Part};
    crate::check_out_file(out)?;
    let version = FmiVersion::parse(fmi)
        .ok_or_else(|| Failure::Input(anyhow::anyhow!("--fmi `{fmi}`: allowed 2 or 3")))?;
    let (name, scenario, model) = load(path)?;
    let input = |e: String| Failure::Input(anyhow::anyhow!("{name}: {e}"));
    let (_, so) = binary()?;
    // The controller and reference FMUs carry the scenario without its plant FMU (their own
    // design needs only the nominal model).
    let mut own = scenario.clone();
    own.plant.fmu = None;
    let own_model = own.build().map_err(|e| input(e.to_string()))?;
    let connectors = |kind: Kind| -> Vec<(String, &'static str, String)> {
        variables(kind, &own_model)
            .into_iter()
            .filter_map(|v| match v.causality {
                Causality::Input => Some((v.name, "input", v.unit.name)),
                Causality::Output => Some((v.name, "output", v.unit.name)),
                Causality::Parameter => None,
            })
            .collect()
    };
    let mut units: Vec<(String, [i32; 5])> = Vec::new();
    for kind in [Kind::Controller, Kind::Reference, Kind::Plant] {
        for v in variables(kind, &own_model) {
            if v.causality != Causality::Parameter && !units.iter().any(|(n, _)| *n == v.unit.name)
            {
                units.push((v.unit.name, v.unit.base));
            }
        }
    }
    let fmu = |kind: Kind| -> Result<Vec<u8>, Failure> {
        madrc_fmu::instance::check_supported(kind, &own_model, &own).map_err(input)?;
        madrc_fmu::package::fmu_bytes(kind, version, &own, &name, &own_model, &so)
            .map_err(|e| Failure::Run(e.into()))
    };
    let controller = connectors(Kind::Controller);
    let reference = connectors(Kind::Reference);
    let (plant, plant_in, plant_out) = match &model.plant_fmu {
        Some(spec) => {
            let bytes = std::fs::read(&spec.path).map_err(|e| {
                input(format!(
                    "[plant.fmu] path `{}`: cannot read ({e})",
                    spec.path.display()
                ))
            })?;
            let part = Part {
                name: "plant".into(),
                fmu: bytes,
                connectors: vec![
                    (spec.input.clone(), "input", "V".into()),
                    (spec.output.clone(), "output", "m".into()),
                ],
                start: spec.start.clone(),
            };
            (part, spec.input.clone(), spec.output.clone())
        }
        None => {
            let part = Part {
                name: "plant".into(),
                fmu: fmu(Kind::Plant)?,
                connectors: connectors(Kind::Plant),
                start: Vec::new(),
            };
            (part, "u".to_string(), "y".to_string())
        }
    };
    let mut connections: Vec<ssp::Connection> = vec![
        ("plant".into(), plant_out, "controller".into(), "y".into()),
        ("controller".into(), "u".into(), "plant".into(), plant_in),
    ];
    for (r, _, _) in &reference {
        connections.push((
            "reference".into(),
            r.clone(),
            "controller".into(),
            r.clone(),
        ));
    }
    let parts = vec![
        Part {
            name: "reference".into(),
            fmu: fmu(Kind::Reference)?,
            connectors: reference,
            start: Vec::new(),
        },
        Part {
            name: "controller".into(),
            fmu: fmu(Kind::Controller)?,
            connectors: controller,
            start: Vec::new(),
        },
        plant,
    ];
    let ssd = ssp::ssd(
        &madrc_fmu::description::ident_stem(&name),
        &parts,
        &connections,
        &units,
        model.settings.duration,
        model.settings.ts,
    );
    // The reference as a table: y* at every sample [s, m].
    let ts = model.settings.ts;
    let samples = (model.settings.duration / ts).round() as u64;
    let mut table = String::from("time,y_ref\n");
    let mut r = [0.0];
    for k in 0..=samples {
        let t = k as f64 * ts;
        model.reference.derivatives(t, &mut r);
        table += &format!("{t:e},{:e}\n", r[0]);
    }
    let bytes = ssp::ssp_bytes(&ssd, &parts, &table).map_err(|e| Failure::Run(e.into()))?;
    write_file(out, &bytes)?;
    print(&format!(
        "{name}: the loop (reference, controller and {} plant FMUs, FMI {}) as SSP 1.0 in {}\n",
        if model.plant_fmu.is_some() {
            "the scenario's"
        } else {
            "madrc's"
        },
        version.name(),
        out.display()
    ))
    .map_err(|e| Failure::Run(e.into()))
}
