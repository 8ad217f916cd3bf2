//! What madrc reads of a plant FMU's `modelDescription.xml`: the version, the GUID, the
//! co-simulation model identifier and the Real variables with their value references and
//! causalities. Fuzzed (`fuzz/fuzz_targets/fmu_description.rs`).

use std::collections::HashMap;

/// Largest `modelDescription.xml` read [bytes] (a description of 100 000 variables is about 30 MB).
pub const DESCRIPTION_LIMIT: u64 = 64 << 20;

/// A plant FMU's model description, as far as madrc uses it.
#[derive(Clone, Debug, PartialEq)]
pub struct Description {
    /// `guid`, passed to `fmi2Instantiate`.
    pub guid: String,
    /// `<CoSimulation modelIdentifier>`: the binary's name.
    pub model_identifier: String,
    /// Real variables by name: (value reference, causality).
    pub reals: HashMap<String, (u32, String)>,
    /// Every variable's value reference by name, of any type (for the alias check).
    pub all: Vec<(String, u32, &'static str)>,
}

/// Parses a model description: FMI 2.0, co-simulation, a model identifier that is a plain file
/// name, unique variable names. `Err` is one sentence (the caller prefixes the file).
pub fn parse_description(xml: &str) -> Result<Description, String> {
    let doc = roxmltree::Document::parse_with_options(
        xml,
        roxmltree::ParsingOptions {
            allow_dtd: false,
            nodes_limit: 4_000_000,
        },
    )
    .map_err(|e| format!("modelDescription.xml: {}", clip_to(&e.to_string(), 200)))?;
    let root = doc.root_element();
    let version = root.attribute("fmiVersion").unwrap_or("");
    if version != "2.0" {
        return Err(format!(
            "fmiVersion = \"{}\": madrc imports FMI 2.0 co-simulation FMUs",
            clip(version)
        ));
    }
    let guid = root.attribute("guid").unwrap_or("").to_string();
    if guid.contains('\0') {
        return Err("modelDescription.xml: a guid with a NUL character".into());
    }
    let cs = root
        .children()
        .find(|n| n.has_tag_name("CoSimulation"))
        .ok_or("no <CoSimulation> in modelDescription.xml: a model-exchange FMU; madrc imports co-simulation FMUs only")?;
    let id = cs
        .attribute("modelIdentifier")
        .ok_or("<CoSimulation> without a modelIdentifier")?;
    // The identifier names a file in binaries/linux64: a C identifier (FMI 2.0, section 2.2.1).
    let ident = !id.is_empty()
        && id.len() <= 200
        && id.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_')
        && !id.as_bytes()[0].is_ascii_digit();
    if !ident {
        return Err(format!(
            "<CoSimulation modelIdentifier=\"{}\">: allowed a C identifier (letters, digits, _), as FMI 2.0 requires",
            clip(id)
        ));
    }
    let mut reals = HashMap::new();
    let mut all = Vec::new();
    let mut names = std::collections::HashSet::new();
    if let Some(vars) = root.children().find(|n| n.has_tag_name("ModelVariables")) {
        for v in vars.children().filter(|n| n.has_tag_name("ScalarVariable")) {
            let Some(name) = v.attribute("name") else {
                return Err("a <ScalarVariable> without a name".into());
            };
            if !names.insert(name) {
                return Err(format!(
                    "variable name \"{}\" declared twice in modelDescription.xml: FMI 2.0 requires unique names",
                    clip(name)
                ));
            }
            let ty = ["Real", "Integer", "Boolean", "String", "Enumeration"]
                .into_iter()
                .find(|t| v.children().any(|c| c.has_tag_name(*t)));
            let vr = v
                .attribute("valueReference")
                .and_then(|r| r.parse::<u32>().ok());
            let (Some(ty), Some(vr)) = (ty, vr) else {
                continue;
            };
            all.push((name.to_string(), vr, ty));
            if ty == "Real" {
                let causality = v.attribute("causality").unwrap_or("local").to_string();
                reals.insert(name.to_string(), (vr, causality));
            }
        }
    }
    Ok(Description {
        guid,
        model_identifier: id.to_string(),
        reals,
        all,
    })
}

/// At most 80 characters of an FMU's text, control characters escaped: what goes into a
/// message or a terminal.
pub fn clip(s: &str) -> String {
    clip_to(s, 80)
}

pub use crate::base::text::clip_to;

#[cfg(test)]
mod tests {
    use super::*;

    fn doc(vars: &str) -> String {
        format!(
            r#"<?xml version="1.0"?><fmiModelDescription fmiVersion="2.0" modelName="m" guid="{{1}}"><CoSimulation modelIdentifier="plant"/><ModelVariables>{vars}</ModelVariables></fmiModelDescription>"#
        )
    }

    #[test]
    fn reals_are_read_and_duplicate_names_refused() {
        let d = parse_description(&doc(r#"<ScalarVariable name="u" valueReference="1" causality="input"><Real/></ScalarVariable><ScalarVariable name="n" valueReference="1"><Integer/></ScalarVariable>"#)).unwrap();
        assert_eq!(d.reals["u"], (1, "input".to_string()));
        assert_eq!(d.all.len(), 2);
        let e = parse_description(&doc(r#"<ScalarVariable name="u" valueReference="1"><Real/></ScalarVariable><ScalarVariable name="u" valueReference="2"><Real/></ScalarVariable>"#)).unwrap_err();
        assert!(e.contains("\"u\" declared twice"), "{e}");
    }

    #[test]
    fn an_identifier_that_is_a_path_is_refused() {
        for id in ["../../x", "a/b", "", "x\u{0}y", "1x"] {
            let xml = doc("").replace(
                "modelIdentifier=\"plant\"",
                &format!("modelIdentifier=\"{}\"", id.replace('\0', "&#0;")),
            );
            assert!(parse_description(&xml).is_err(), "{id:?}");
        }
    }

    #[test]
    fn clip_escapes_and_bounds() {
        assert_eq!(clip("a\u{1b}[2J\n"), "a\\u{1b}[2J\\n");
        assert_eq!(clip_to("abcdef", 3), "abc...");
    }
}
