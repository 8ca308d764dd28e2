//! Human-readable descriptions printed by the command line: the plan of a run
//! (`reproduce --dry-run`) and the registries (`urlab list`), as lines of text.

use super::Plan;
use crate::registry;

/// The plan: tables, seeds, gamma, output, the profile's name, the suites, and per row
/// whether it runs.
pub fn plan(plan: &Plan) -> Vec<String> {
    let mut out = vec![
        format!(
            "tables {}; {} seeds (--seeds, or the profile's); gamma {}; output {}",
            plan.tables
                .iter()
                .map(|t| t.id.name())
                .collect::<Vec<_>>()
                .join(", "),
            plan.spec.seeds,
            plan.spec.gamma,
            plan.spec.out_dir.display()
        ),
        format!(
            "profile {} (printed resolved on stdout; --set section.key=value overrides a key)",
            plan.spec.profile.name
        ),
        format!(
            "suites: goal {} tasks, rni {} tasks",
            plan.suite(super::record::SuiteId::Goal).suite.tasks.len(),
            plan.suite(super::record::SuiteId::Rni).suite.tasks.len()
        ),
    ];
    for t in &plan.tables {
        out.push(format!("{}:", t.id.title()));
        for pr in &t.rows {
            let status = match pr.entries {
                None => "not implemented",
                Some(_) if !plan.selected(pr.row.label) => "not selected",
                Some(_) => "runs",
            };
            out.push(format!(
                "  {:10} {} + {}: {status}",
                pr.row.label, pr.row.learner, pr.row.inference
            ));
        }
    }
    out
}

/// The registered learners, inference phases and every valid (learner, inference) pair.
pub fn registries() -> Vec<String> {
    let mut out = vec!["learners:".to_string()];
    for l in registry::LEARNERS {
        out.push(format!(
            "  {:8} {:8} [{}] {}",
            l.name,
            l.family,
            l.caps.names().join(", "),
            l.summary
        ));
    }
    out.push("inference phases:".into());
    for i in registry::INFERENCES {
        out.push(format!(
            "  {:8} needs [{}] {}",
            i.name,
            i.requires.names().join(", "),
            i.summary
        ));
    }
    out.push("valid pairs:".into());
    for (l, i) in registry::valid_pairs() {
        out.push(format!("  {} + {}", l.name, i.name));
    }
    out
}
