//! The calibrated contact written back into the model file: the text of the original `.osim`
//! with only the numbers changed (sphere `location`s, the `stiffness`/`dissipation` of every
//! `SmoothSphereHalfSpaceForce` on a calibrated sphere, and the height of ground
//! `ContactHalfSpace`s), so every other element, comment and the file version stay as they were.
//! OpenSim 3.x `HuntCrossleyForce` parameters are left alone: that non-smooth model is not the
//! one calibrated.

use super::CalibratedContact;
use roxmltree::{Document, Node};

fn child<'a, 'i>(node: Node<'a, 'i>, name: &str) -> Option<Node<'a, 'i>> {
    node.children()
        .find(|c| c.is_element() && c.tag_name().name() == name)
}

fn last_component(p: &str) -> &str {
    p.trim()
        .trim_end_matches('/')
        .rsplit('/')
        .next()
        .unwrap_or("")
}

/// The byte range of an element's text (its single text child).
fn text_range(node: Node<'_, '_>) -> Option<std::ops::Range<usize>> {
    node.children().find(|c| c.is_text()).map(|t| t.range())
}

/// Returns `text` with the contact numbers replaced; the error names the element at fault.
pub fn update_contact(text: &str, contact: &CalibratedContact) -> Result<String, String> {
    // OpenSim 3.x element names such as `HuntCrossleyForce::ContactParameters` are not XML
    // names; the same-length substitution keeps every byte range valid for `text`.
    let parsable = text.replace("::", "__");
    let doc = Document::parse(&parsable).map_err(|e| format!("cannot parse the model XML: {e}"))?;
    let mut edits: Vec<(std::ops::Range<usize>, String)> = Vec::new();
    let mut edit = |node: Node<'_, '_>, tag: &str, value: String, owner: &str| {
        let range = child(node, tag)
            .and_then(text_range)
            .ok_or_else(|| format!("{owner}: no <{tag}> value to update"))?;
        edits.push((range, value));
        Ok::<(), String>(())
    };
    let mut found = vec![false; contact.spheres.len()];
    for node in doc.descendants().filter(|n| n.is_element()) {
        let name = node.attribute("name").unwrap_or("");
        match node.tag_name().name() {
            "ContactSphere" => {
                if let Some(k) = contact.spheres.iter().position(|s| s.name == name) {
                    let l = contact.spheres[k].location;
                    edit(
                        node,
                        "location",
                        format!("{} {} {}", l[0], l[1], l[2]),
                        &format!("ContactSphere `{name}`"),
                    )?;
                    found[k] = true;
                }
            }
            "SmoothSphereHalfSpaceForce" => {
                let sphere = child(node, "socket_sphere")
                    .and_then(|s| s.text())
                    .map(last_component)
                    .unwrap_or("");
                if contact.spheres.iter().any(|s| s.name == sphere) {
                    let owner = format!("SmoothSphereHalfSpaceForce `{name}`");
                    edit(node, "stiffness", format!("{}", contact.stiffness), &owner)?;
                    edit(
                        node,
                        "dissipation",
                        format!("{}", contact.dissipation),
                        &owner,
                    )?;
                }
            }
            "ContactHalfSpace" => {
                let frame = child(node, "socket_frame")
                    .or_else(|| child(node, "body_name"))
                    .and_then(|s| s.text())
                    .map(last_component)
                    .unwrap_or("");
                if frame == "ground" {
                    let owner = format!("ContactHalfSpace `{name}`");
                    let loc = child(node, "location")
                        .and_then(|l| l.text())
                        .ok_or_else(|| format!("{owner}: no <location>"))?;
                    let v: Vec<f64> = loc
                        .split_whitespace()
                        .map(|x| x.parse::<f64>())
                        .collect::<Result<_, _>>()
                        .map_err(|e| format!("{owner}: bad <location> `{loc}`: {e}"))?;
                    if v.len() != 3 {
                        return Err(format!("{owner}: <location> `{loc}` needs 3 numbers"));
                    }
                    edit(
                        node,
                        "location",
                        format!("{} {} {}", v[0], contact.floor_height_m, v[2]),
                        &owner,
                    )?;
                }
            }
            _ => {}
        }
    }
    if let Some(k) = found.iter().position(|f| !f) {
        return Err(format!(
            "no ContactSphere `{}` in the model file",
            contact.spheres[k].name
        ));
    }
    edits.sort_by_key(|(r, _)| r.start);
    let mut out = String::with_capacity(text.len());
    let mut at = 0;
    for (range, value) in edits {
        out.push_str(&text[at..range.start]);
        out.push_str(&value);
        at = range.end;
    }
    out.push_str(&text[at..]);
    Ok(out)
}
