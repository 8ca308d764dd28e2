//! The `urlab` command line.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use urlab::env::{GridWorld, N_ACTIONS};
use urlab::error::{Error, Result};
use urlab::io::write_atomic;
use urlab::lab::{self, Plan, RunSpec};
use urlab::profile::Profile;
use urlab::{exact, policy, registry, tasks};

#[derive(Parser)]
#[command(
    name = "urlab",
    version,
    about = "Compare unsupervised RL algorithms through the successor measures they approximate"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Regenerate the committed task suites (tasks/goal.csv, tasks/rni.csv) byte for byte.
    Tasks {
        /// Output directory.
        #[arg(long, default_value = "tasks")]
        out: PathBuf,
    },
    /// Exact optimal values: per task, free state and action, Q* and whether the action is optimal.
    Oracle {
        /// A task-suite CSV (header `task,0,...,120`, then name and r(s) per row).
        #[arg(long)]
        tasks: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 0.99)]
        gamma: f64,
    },
    /// The exact successor measure M^pi as CSV (header `s,a,0,...,120`; rows s*5 + a).
    Measure {
        /// `uniform`, or a policy CSV (`s,0,1,2,3,4` header, then the state and 5 probabilities per row).
        #[arg(long, default_value = "uniform")]
        policy: String,
        #[arg(long, default_value_t = 0.99)]
        gamma: f64,
        #[arg(long)]
        out: PathBuf,
    },
    /// Run the rows of Table 3 or 4 over seeds and write results/.
    Reproduce {
        /// Which table: 3 or 4 (default: both).
        #[arg(long)]
        table: Option<u8>,
        /// Seeds per row (default: the profile's).
        #[arg(long)]
        seeds: Option<usize>,
        /// quick | default | paper.
        #[arg(long, default_value = "default")]
        profile: String,
        #[arg(long, default_value_t = 0.99)]
        gamma: f64,
        /// Output directory (default: results/ for the default profile, results/<profile>/ otherwise).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Use this goal suite CSV instead of the built-in one.
        #[arg(long)]
        goal_tasks: Option<PathBuf>,
        /// Use this RNI suite CSV instead of the committed one.
        #[arg(long)]
        rni_tasks: Option<PathBuf>,
        /// Print the plan and the profile's parameters, run nothing.
        #[arg(long)]
        dry_run: bool,
    },
    /// List registered learners, inference phases and every valid (learner, inference) pair.
    List,
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Tasks { out } => {
            let env = GridWorld::four_room();
            tasks::write_csv(
                &tasks::goal_suite(&env),
                env.n_states(),
                &out.join("goal.csv"),
            )?;
            tasks::write_csv(
                &tasks::rni_suite(&env, tasks::RNI_TASKS, tasks::RNI_SEED),
                env.n_states(),
                &out.join("rni.csv"),
            )?;
            println!(
                "wrote {} and {}",
                out.join("goal.csv").display(),
                out.join("rni.csv").display()
            );
        }
        Command::Oracle {
            tasks: path,
            out,
            gamma,
        } => {
            let env = GridWorld::four_room();
            let suite = tasks::read_csv(&path, env.n_states())?;
            let mut text = String::from("task,s,a,q_star,optimal\n");
            for task in &suite.tasks {
                let q = exact::value_iteration(&env, &task.reward, gamma)?;
                let opt = exact::optimal_actions(&q);
                for &s in env.free_states() {
                    for a in 0..N_ACTIONS {
                        text.push_str(&format!(
                            "{},{s},{a},{},{}\n",
                            task.name,
                            q[(s, a)],
                            opt[s][a] as u8
                        ));
                    }
                }
            }
            write_atomic(&out, text.as_bytes())?;
            println!("wrote {} ({} tasks)", out.display(), suite.tasks.len());
        }
        Command::Measure {
            policy: which,
            gamma,
            out,
        } => {
            let env = GridWorld::four_room();
            let pi = if which == "uniform" {
                policy::uniform(&env)
            } else {
                policy::read_csv(&env, &PathBuf::from(&which))?
            };
            let m = exact::successor_measure(&env, &pi, gamma)?;
            let mut text = String::from("s,a");
            for j in 0..env.n_states() {
                text.push_str(&format!(",{j}"));
            }
            text.push('\n');
            for s in 0..env.n_states() {
                for a in 0..N_ACTIONS {
                    text.push_str(&format!("{s},{a}"));
                    for j in 0..env.n_states() {
                        text.push_str(&format!(",{}", m[(s * N_ACTIONS + a, j)]));
                    }
                    text.push('\n');
                }
            }
            write_atomic(&out, text.as_bytes())?;
            println!("wrote {}", out.display());
        }
        Command::Reproduce {
            table,
            seeds,
            profile,
            gamma,
            out,
            goal_tasks,
            rni_tasks,
            dry_run,
        } => {
            let profile = Profile::by_name(&profile)?;
            let out_dir = out.clone().unwrap_or_else(|| {
                if profile.name == "default" {
                    PathBuf::from("results")
                } else {
                    PathBuf::from("results").join(profile.name)
                }
            });
            let tables: Vec<u8> = match table {
                Some(t) => vec![t],
                None => vec![3, 4],
            };
            for table in tables {
                let spec = RunSpec {
                    table,
                    seeds: seeds.unwrap_or(profile.seeds),
                    profile: profile.clone(),
                    gamma,
                    out_dir: out_dir.clone(),
                    goal_csv: goal_tasks.clone(),
                    rni_csv: rni_tasks.clone(),
                    show_progress: !dry_run,
                };
                let plan = Plan::build(spec)?;
                if dry_run {
                    println!("table {}: {:#?}", plan.spec.table, plan.spec.profile);
                    println!(
                        "suites: goal {} tasks, rni {} tasks",
                        plan.suites[0].0.tasks.len(),
                        plan.suites[1].0.tasks.len()
                    );
                    for pr in &plan.rows {
                        let status = if pr.entries.is_some() {
                            "runs"
                        } else {
                            "not implemented"
                        };
                        println!(
                            "  {:10} {} + {}: {status}",
                            pr.row.label, pr.row.learner, pr.row.inference
                        );
                    }
                    continue;
                }
                let t0 = std::time::Instant::now();
                lab::run(&plan)?;
                println!(
                    "wrote {} and its summary in {:.1}s",
                    plan.raw_path().display(),
                    t0.elapsed().as_secs_f64()
                );
            }
        }
        Command::List => {
            println!("learners:");
            for l in registry::LEARNERS {
                println!(
                    "  {:8} {:8} [{}] {}",
                    l.name,
                    l.family,
                    l.caps.names().join(", "),
                    l.summary
                );
            }
            println!("inference phases:");
            for i in registry::INFERENCES {
                println!(
                    "  {:8} needs [{}] {}",
                    i.name,
                    i.requires.names().join(", "),
                    i.summary
                );
            }
            println!("valid pairs:");
            for (l, i) in registry::valid_pairs() {
                println!("  {} + {}", l.name, i.name);
            }
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    faer::set_global_parallelism(faer::Par::Seq);
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("urlab: {e}");
            match e {
                Error::Input(_) | Error::Param { .. } => ExitCode::from(2),
                _ => ExitCode::FAILURE,
            }
        }
    }
}
