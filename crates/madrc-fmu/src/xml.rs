//! `modelDescription.xml` for FMI 2.0 and FMI 3.0 (co-simulation) from the variables of
//! [`crate::description`].

use crate::description::*;
use madrc::scenario::Model;

/// `s` as XML attribute text.
pub(crate) fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// `modelDescription.xml` of `kind` for the scenario `name` built as `model`.
pub fn model_description(kind: Kind, name: &str, model: &Model, guid: &str) -> String {
    let vars = variables(kind, model);
    let mut x = String::new();
    x += "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
    x += &format!(
        "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"{}\" guid=\"{guid}\" description=\"{}\" generationTool=\"madrc {}\" variableNamingConvention=\"flat\" numberOfEventIndicators=\"0\">\n",
        escape(&model_name(kind, name)),
        escape(timing(kind)),
        env!("CARGO_PKG_VERSION"),
    );
    x += &format!(
        "  <CoSimulation modelIdentifier=\"{}\" canHandleVariableCommunicationStepSize=\"true\" canInterpolateInputs=\"false\" maxOutputDerivativeOrder=\"0\" canRunAsynchronuously=\"false\" canBeInstantiatedOnlyOncePerProcess=\"false\" canNotUseMemoryManagementFunctions=\"true\" canGetAndSetFMUstate=\"false\" canSerializeFMUstate=\"false\" providesDirectionalDerivative=\"false\"/>\n",
        kind.model_identifier()
    );
    x += &unit_definitions(&vars);
    x += "  <DefaultExperiment startTime=\"0.0\" ";
    x += &format!(
        "stopTime=\"{}\" stepSize=\"{}\"/>\n",
        model.settings.duration, model.settings.ts
    );
    x += "  <ModelVariables>\n";
    for v in &vars {
        let (causality, variability, initial) = match v.causality {
            Causality::Input => ("input", "continuous", None),
            // The controller's outputs follow its inputs at a sample instant (feedthrough).
            Causality::Output if kind == Kind::Controller => {
                ("output", "discrete", Some("calculated"))
            }
            Causality::Output => ("output", "continuous", Some("exact")),
            Causality::Parameter => ("parameter", "fixed", Some("exact")),
        };
        x += &format!(
            "    <ScalarVariable name=\"{}\" valueReference=\"{}\" description=\"{}\" causality=\"{causality}\" variability=\"{variability}\"{}>\n",
            escape(&v.name),
            v.vr,
            escape(&v.description),
            initial.map_or(String::new(), |i| format!(" initial=\"{i}\"")),
        );
        let start = if initial == Some("calculated") {
            String::new()
        } else {
            format!(" start=\"{:e}\"", v.start)
        };
        x += &format!("      <Real unit=\"{}\"{start}/>\n", escape(&v.unit.name));
        x += "    </ScalarVariable>\n";
    }
    x += "  </ModelVariables>\n";
    let (outputs, depends) = output_dependencies(kind, &vars);
    let outputs: Vec<usize> = outputs.iter().map(|i| i + 1).collect();
    let depends = depends
        .iter()
        .map(|i| (i + 1).to_string())
        .collect::<Vec<_>>()
        .join(" ");
    x += "  <ModelStructure>\n    <Outputs>\n";
    for i in &outputs {
        x += &format!("      <Unknown index=\"{i}\" dependencies=\"{depends}\"/>\n");
    }
    x += "    </Outputs>\n";
    if kind == Kind::Controller {
        x += "    <InitialUnknowns>\n";
        for i in &outputs {
            x += &format!("      <Unknown index=\"{i}\"/>\n");
        }
        x += "    </InitialUnknowns>\n";
    }
    x += "  </ModelStructure>\n</fmiModelDescription>\n";
    x
}

/// The unit definitions of `vars` (FMI 2.0 and 3.0 write them alike).
fn unit_definitions(vars: &[Var]) -> String {
    let mut units: Vec<&Unit> = vars.iter().map(|v| &v.unit).collect();
    units.sort_by(|a, b| a.name.cmp(&b.name));
    units.dedup();
    let mut x = String::from("  <UnitDefinitions>\n");
    for u in &units {
        let mut attrs = String::new();
        for (k, e) in ["m", "s", "kg", "A", "rad"].iter().zip(u.base) {
            if e != 0 {
                attrs += &format!(" {k}=\"{e}\"");
            }
        }
        x += &format!(
            "    <Unit name=\"{}\"><BaseUnit{attrs}/></Unit>\n",
            escape(&u.name)
        );
    }
    x += "  </UnitDefinitions>\n";
    x
}

/// Which variables the outputs depend on: the controller's on its inputs (direct feedthrough at
/// a sample instant), the plant's on none. Positions in `vars`.
fn output_dependencies(kind: Kind, vars: &[Var]) -> (Vec<usize>, Vec<usize>) {
    let of = |c: Causality| -> Vec<usize> {
        vars.iter()
            .enumerate()
            .filter(|(_, v)| v.causality == c)
            .map(|(i, _)| i)
            .collect()
    };
    let depends = match kind {
        Kind::Controller => of(Causality::Input),
        Kind::Plant | Kind::Reference => Vec::new(),
    };
    (of(Causality::Output), depends)
}

/// The FMI 3.0 value reference of the variable at position `i` (0 is `time`).
pub fn vr3(i: usize) -> u32 {
    i as u32 + 1
}

/// `modelDescription.xml` (FMI 3.0 co-simulation) of `kind` for the scenario `name` built as
/// `model`: the variables of [`variables`] as `Float64`, value reference = position + 1, after
/// the independent variable `time` (0). No clocks: the sampling is the FMI 2.0 FMU's (see
/// [`timing`]), which every co-simulation master can run, while clocked co-simulation needs
/// event mode, which few masters implement.
pub fn model_description_3(kind: Kind, name: &str, model: &Model, token: &str) -> String {
    let vars = variables(kind, model);
    let mut x = String::new();
    x += "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
    x += &format!(
        "<fmiModelDescription fmiVersion=\"3.0\" modelName=\"{}\" instantiationToken=\"{token}\" description=\"{}\" generationTool=\"madrc {}\" variableNamingConvention=\"flat\">\n",
        escape(&model_name(kind, name)),
        escape(timing(kind)),
        env!("CARGO_PKG_VERSION"),
    );
    x += &format!(
        "  <CoSimulation modelIdentifier=\"{}\" canHandleVariableCommunicationStepSize=\"true\" canBeInstantiatedOnlyOncePerProcess=\"false\" canGetAndSetFMUState=\"false\" canSerializeFMUState=\"false\" providesDirectionalDerivatives=\"false\" providesAdjointDerivatives=\"false\" providesPerElementDependencies=\"false\" hasEventMode=\"false\" providesIntermediateUpdate=\"false\" canReturnEarlyAfterIntermediateUpdate=\"false\" providesEvaluateDiscreteStates=\"false\"/>\n",
        kind.model_identifier()
    );
    let mut all = vars.clone();
    all.push(var("time", Causality::Input, Unit::second(), 0.0, ""));
    x += &unit_definitions(&all);
    x += &format!(
        "  <DefaultExperiment startTime=\"0.0\" stopTime=\"{}\" stepSize=\"{}\"/>\n",
        model.settings.duration, model.settings.ts
    );
    x += "  <ModelVariables>\n";
    x += "    <Float64 name=\"time\" valueReference=\"0\" causality=\"independent\" variability=\"continuous\" unit=\"s\" description=\"simulation time\"/>\n";
    for (i, v) in vars.iter().enumerate() {
        let (causality, variability, initial) = match v.causality {
            Causality::Input => ("input", "continuous", None),
            Causality::Output if kind == Kind::Controller => {
                ("output", "discrete", Some("calculated"))
            }
            Causality::Output => ("output", "continuous", Some("exact")),
            Causality::Parameter => ("parameter", "fixed", Some("exact")),
        };
        let start = if initial == Some("calculated") {
            String::new()
        } else {
            format!(" start=\"{:e}\"", v.start)
        };
        x += &format!(
            "    <Float64 name=\"{}\" valueReference=\"{}\" description=\"{}\" causality=\"{causality}\" variability=\"{variability}\"{} unit=\"{}\"{start}/>\n",
            escape(&v.name),
            vr3(i),
            escape(&v.description),
            initial.map_or(String::new(), |i| format!(" initial=\"{i}\"")),
            escape(&v.unit.name),
        );
    }
    x += "  </ModelVariables>\n";
    let (outputs, depends) = output_dependencies(kind, &vars);
    let depends: Vec<String> = depends.iter().map(|i| vr3(*i).to_string()).collect();
    x += "  <ModelStructure>\n";
    for i in &outputs {
        x += &format!(
            "    <Output valueReference=\"{}\" dependencies=\"{}\"/>\n",
            vr3(*i),
            depends.join(" ")
        );
    }
    if kind == Kind::Controller {
        for i in &outputs {
            x += &format!("    <InitialUnknown valueReference=\"{}\"/>\n", vr3(*i));
        }
    }
    x += "  </ModelStructure>\n</fmiModelDescription>\n";
    x
}
