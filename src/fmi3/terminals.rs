//! FMI 3.0's `terminalsAndIcons/terminalsAndIcons.xml` of a model: its terminals, each a group of variables that a
//! system tool connects in one connection (FMI 3.0, section 2.4.9). The archive carries the model's icon beside
//! it, `terminalsAndIcons/icon.png`.

use crate::core::xml::Xml;
use crate::core::Model;

/// How the members of two terminals pair: by member name (FMI 3.0's predefined rule "plug").
const MATCHING_RULE: &str = "plug";
/// The members are causal signals: an output of one model drives the input of the same name of the other.
const VARIABLE_KIND: &str = "signal";

/// The `terminalsAndIcons.xml` of model `M`; `None` when the model declares no terminal.
pub fn terminals_and_icons<M: Model>() -> Option<String> {
    if M::TERMINALS.is_empty() {
        return None;
    }
    let mut xml = Xml::new();
    xml.open("fmiTerminalsAndIcons", &[("fmiVersion", "3.0")]);
    xml.open("Terminals", &[]);
    for terminal in M::TERMINALS {
        let attributes = [
            ("name", terminal.name),
            ("matchingRule", MATCHING_RULE),
            ("terminalKind", terminal.kind),
            ("description", terminal.description),
        ];
        xml.open("Terminal", &attributes);
        for member in terminal.members {
            xml.empty(
                "TerminalMemberVariable",
                &[("variableName", member), ("memberName", member), ("variableKind", VARIABLE_KIND)],
            );
        }
        xml.close("Terminal");
    }
    xml.close("Terminals");
    xml.close("fmiTerminalsAndIcons");
    Some(String::from_utf8(xml.finish()).expect("the document is UTF-8"))
}
