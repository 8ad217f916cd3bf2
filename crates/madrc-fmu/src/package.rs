//! The FMU archive: `modelDescription.xml`, `binaries/<platform>/<modelIdentifier>.so`
//! (`linux64` for FMI 2.0, `x86_64-linux` for 3.0), `resources/scenario.toml`, `resources/kind`,
//! `resources/guid` (the GUID or instantiation token).

use crate::description::{guid, FmiVersion, Kind};
use crate::xml::{model_description, model_description_3};
use madrc::scenario::{Model, Scenario};
use std::io::Write;

/// The archive's bytes for `kind` of the scenario (`name` as the messages call it) in FMI
/// `version`, with `binary` the contents of `libmadrc_fmu.so` built for this platform (one
/// library exports both versions' functions).
pub fn fmu_bytes(
    kind: Kind,
    version: FmiVersion,
    scenario: &Scenario,
    name: &str,
    model: &Model,
    binary: &[u8],
) -> Result<Vec<u8>, zip::result::ZipError> {
    let toml = scenario.to_toml();
    let id = guid(kind, &toml);
    let xml = match version {
        FmiVersion::V2 => model_description(kind, name, model, &id),
        FmiVersion::V3 => model_description_3(kind, name, model, &id),
    };
    let platform = version.platform();
    let mut zw = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let deflate = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    let exec = deflate.unix_permissions(0o755);
    zw.start_file("modelDescription.xml", deflate)?;
    zw.write_all(xml.as_bytes())?;
    zw.add_directory("binaries/", deflate)?;
    zw.add_directory(format!("binaries/{platform}/"), deflate)?;
    zw.start_file(
        format!("binaries/{platform}/{}.so", kind.model_identifier()),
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
    zw.write_all(documentation(kind, version, name).as_bytes())?;
    Ok(zw.finish()?.into_inner())
}

fn documentation(kind: Kind, version: FmiVersion, name: &str) -> String {
    let name = crate::description::model_name(kind, name);
    format!(
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>madrc {k}</title></head><body>\
         <h1>madrc {k} FMU</h1><p>Model: {name}. FMI {v} co-simulation, {p}.</p><p>{t}</p>\
         <p>Not supported: model exchange, scheduled execution, clocks, event mode, get/set/serialize \
         FMU state, directional derivatives.</p></body></html>\n",
        k = kind.name(),
        v = version.name(),
        p = version.platform(),
        t = crate::description::timing(kind),
    )
}
