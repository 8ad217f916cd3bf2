//! The FMU archive: `modelDescription.xml`, `binaries/linux64/<modelIdentifier>.so`,
//! `resources/scenario.toml`, `resources/kind`, `resources/guid`.

use crate::description::{guid, model_description, Kind};
use madrc::scenario::{Model, Scenario};
use std::io::Write;

/// The archive's bytes for `kind` of the scenario (`name` as the messages call it), with
/// `binary` the contents of `libmadrc_fmu.so` built for this platform.
pub fn fmu_bytes(
    kind: Kind,
    scenario: &Scenario,
    name: &str,
    model: &Model,
    binary: &[u8],
) -> Result<Vec<u8>, zip::result::ZipError> {
    let toml = scenario.to_toml();
    let id = guid(kind, &toml);
    let xml = model_description(kind, name, model, &id);
    let mut zw = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let deflate = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    let exec = deflate.unix_permissions(0o755);
    zw.start_file("modelDescription.xml", deflate)?;
    zw.write_all(xml.as_bytes())?;
    zw.add_directory("binaries/", deflate)?;
    zw.add_directory("binaries/linux64/", deflate)?;
    zw.start_file(
        format!("binaries/linux64/{}.so", kind.model_identifier()),
        exec,
    )?;
    zw.write_all(binary)?;
    zw.add_directory("resources/", deflate)?;
    zw.start_file("resources/scenario.toml", deflate)?;
    zw.write_all(toml.as_bytes())?;
    zw.start_file("resources/kind", deflate)?;
    zw.write_all(kind.name().as_bytes())?;
    zw.start_file("resources/guid", deflate)?;
    zw.write_all(id.as_bytes())?;
    zw.start_file("documentation/index.html", deflate)?;
    zw.write_all(documentation(kind, name).as_bytes())?;
    Ok(zw.finish()?.into_inner())
}

fn documentation(kind: Kind, name: &str) -> String {
    format!(
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>madrc {k}</title></head><body>\
         <h1>madrc {k} FMU</h1><p>Scenario: {name}. FMI 2.0 co-simulation, linux64.</p><p>{t}</p>\
         <p>Not supported: FMI 3.0, model exchange, get/set/serialize FMU state, directional \
         derivatives.</p></body></html>\n",
        k = kind.name(),
        t = crate::description::timing(kind),
    )
}
