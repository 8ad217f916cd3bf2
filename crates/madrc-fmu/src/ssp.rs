//! The loop as one SSP 1.0 file (`madrc fmu --ssp loop.ssp`): `SystemStructure.ssd` connects a
//! reference FMU, the controller FMU and the plant FMU (madrc's, or the scenario's own
//! `[plant.fmu]`), all in `resources/`; `resources/reference.csv` holds the reference as a table
//! (time [s], y* [m]) for tools that drive the loop from a table instead.
//!
//! The reference is an FMU rather than a table component because SSP 1.0 defines components as
//! FMUs (or SSDs and SSPs); table components are one tool's extension.

use crate::xml::escape;
use std::io::Write;

/// One component of the system: its name, the FMU's bytes, and its connectors as
/// (name, `input` / `output`, unit).
pub struct Part {
    /// Element name in the SSD.
    pub name: String,
    /// The FMU archive.
    pub fmu: Vec<u8>,
    /// Connectors: (variable name, kind, unit name).
    pub connectors: Vec<(String, &'static str, String)>,
    /// Start values set through an inline parameter binding: (variable name, value).
    pub start: Vec<(String, f64)>,
}

/// A connection `(from element, from connector, to element, to connector)`.
pub type Connection = (String, String, String, String);

/// `SystemStructure.ssd` of the system `name` of `parts` and `connections`, run from 0 to
/// `stop` [s] with communication step `step` [s] (a vendor annotation that OMSimulator needs to
/// know the system is a co-simulation with a fixed-step master; others ignore it). `units` are
/// (name, SI base-unit exponents of m, s, kg, A, rad).
pub fn ssd(
    name: &str,
    parts: &[Part],
    connections: &[Connection],
    units: &[(String, [i32; 5])],
    stop: f64,
    step: f64,
) -> String {
    let mut x = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    x += &format!(
        "<ssd:SystemStructureDescription xmlns:ssc=\"http://ssp-standard.org/SSP1/SystemStructureCommon\" xmlns:ssd=\"http://ssp-standard.org/SSP1/SystemStructureDescription\" xmlns:ssv=\"http://ssp-standard.org/SSP1/SystemStructureParameterValues\" xmlns:oms=\"https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd\" version=\"1.0\" name=\"{}\" generationTool=\"madrc {}\">\n",
        escape(name),
        env!("CARGO_PKG_VERSION")
    );
    x += "  <ssd:System name=\"loop\">\n    <ssd:Elements>\n";
    for p in parts {
        x += &format!(
            "      <ssd:Component name=\"{}\" type=\"application/x-fmu-sharedlibrary\" source=\"resources/{}.fmu\">\n        <ssd:Connectors>\n",
            escape(&p.name),
            escape(&p.name)
        );
        for (c, kind, unit) in &p.connectors {
            x += &format!(
                "          <ssd:Connector name=\"{}\" kind=\"{kind}\"><ssc:Real unit=\"{}\"/></ssd:Connector>\n",
                escape(c),
                escape(unit)
            );
        }
        x += "        </ssd:Connectors>\n";
        if !p.start.is_empty() {
            x += "        <ssd:ParameterBindings>\n          <ssd:ParameterBinding>\n            <ssd:ParameterValues>\n";
            x += "              <ssv:ParameterSet version=\"1.0\" name=\"start\">\n                <ssv:Parameters>\n";
            for (n, v) in &p.start {
                x += &format!(
                    "                  <ssv:Parameter name=\"{}\"><ssv:Real value=\"{v:e}\"/></ssv:Parameter>\n",
                    escape(n)
                );
            }
            x += "                </ssv:Parameters>\n              </ssv:ParameterSet>\n";
            x += "            </ssd:ParameterValues>\n          </ssd:ParameterBinding>\n        </ssd:ParameterBindings>\n";
        }
        x += "      </ssd:Component>\n";
    }
    x += "    </ssd:Elements>\n    <ssd:Connections>\n";
    for (a, ca, b, cb) in connections {
        x += &format!(
            "      <ssd:Connection startElement=\"{}\" startConnector=\"{}\" endElement=\"{}\" endConnector=\"{}\"/>\n",
            escape(a),
            escape(ca),
            escape(b),
            escape(cb)
        );
    }
    x += "    </ssd:Connections>\n";
    x += "    <ssd:Annotations>\n      <ssc:Annotation type=\"org.openmodelica\">\n        <oms:Annotations>\n          <oms:SimulationInformation>\n";
    x += &format!("            <oms:FixedStepMaster description=\"oms-ma\" stepSize=\"{step:e}\" relativeTolerance=\"1e-4\"/>\n");
    x += "          </oms:SimulationInformation>\n        </oms:Annotations>\n      </ssc:Annotation>\n    </ssd:Annotations>\n";
    x += "  </ssd:System>\n  <ssd:Units>\n";
    for (u, base) in units {
        let mut attrs = String::new();
        for (k, e) in ["m", "s", "kg", "A", "rad"].iter().zip(base) {
            if *e != 0 {
                attrs += &format!(" {k}=\"{e}\"");
            }
        }
        x += &format!(
            "    <ssc:Unit name=\"{}\"><ssc:BaseUnit{attrs}/></ssc:Unit>\n",
            escape(u)
        );
    }
    x += "  </ssd:Units>\n";
    x += &format!("  <ssd:DefaultExperiment startTime=\"0\" stopTime=\"{stop}\"/>\n");
    x += "</ssd:SystemStructureDescription>\n";
    x
}

/// The SSP archive: `SystemStructure.ssd`, each part's FMU as `resources/<name>.fmu`, and
/// `resources/reference.csv`.
pub fn ssp_bytes(ssd: &str, parts: &[Part], table: &str) -> Result<Vec<u8>, zip::result::ZipError> {
    let mut zw = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let deflate = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    zw.start_file("SystemStructure.ssd", deflate)?;
    zw.write_all(ssd.as_bytes())?;
    zw.add_directory("resources/", deflate)?;
    for p in parts {
        // An FMU is a zip already: stored, not compressed again.
        zw.start_file(
            format!("resources/{}.fmu", p.name),
            zip::write::SimpleFileOptions::default()
                .compression_method(zip::CompressionMethod::Stored),
        )?;
        zw.write_all(&p.fmu)?;
    }
    zw.start_file("resources/reference.csv", deflate)?;
    zw.write_all(table.as_bytes())?;
    Ok(zw.finish()?.into_inner())
}
