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
    let mut st = madrc::output::Staged::new(dir).map_err(|e| Failure::Run(e.into()))?;
    st.write(file, &bytes).map_err(|e| Failure::Run(e.into()))?;
    st.commit().map_err(|e| Failure::Run(e.into()))?;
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
