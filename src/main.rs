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

/// What to run: shared by `reproduce`, `merge` and `bench`.
#[derive(clap::Args, Clone)]
struct RunArgs {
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
    /// Run only these rows (comma-separated labels, e.g. SF,PSM+FF); default every row.
    #[arg(long, value_delimiter = ',')]
    rows: Option<Vec<String>>,
    /// An ASCII map file ('#' wall, ' ' or '.' free); default the built-in four-room.
    #[arg(long)]
    map: Option<PathBuf>,
}

impl RunArgs {
    /// One validated spec per requested table.
    fn specs(&self, shard: Option<(usize, usize)>, show_progress: bool) -> Result<Vec<RunSpec>> {
        let profile = Profile::by_name(&self.profile)?;
        let out_dir = self
            .out
            .clone()
            .unwrap_or_else(|| default_out_dir(&profile));
        let tables = match self.table {
            Some(t) => vec![t],
            None => vec![3, 4],
        };
        let specs: Vec<RunSpec> = tables
            .into_iter()
            .map(|table| RunSpec {
                table,
                seeds: self.seeds.unwrap_or(profile.seeds),
                profile: profile.clone(),
                gamma: self.gamma,
                out_dir: out_dir.clone(),
                goal_csv: self.goal_tasks.clone(),
                rni_csv: self.rni_tasks.clone(),
                show_progress,
                shard,
                rows: self.rows.clone(),
                map: self.map.clone(),
            })
            .collect();
        for s in &specs {
            s.validate()?;
        }
        Ok(specs)
    }
}

fn default_out_dir(profile: &Profile) -> PathBuf {
    if profile.name == "default" {
        PathBuf::from("results")
    } else {
        PathBuf::from("results").join(profile.name)
    }
}

/// A multi-objective problem: a built-in one or a map with a multi-objective task file.
#[derive(clap::Args, Clone)]
struct MoArgs {
    /// four-room | dst | dst-concave (`morl` default: all three).
    #[arg(long)]
    env: Option<String>,
    /// An ASCII map file ('#' wall, ' ' free, 'T' terminal, 'S' start), with --tasks.
    #[arg(long, requires = "tasks", conflicts_with = "env")]
    map: Option<PathBuf>,
    /// A multi-objective task file (header `s,<objective>,...`, one row per cell), with --map.
    #[arg(long, requires = "map")]
    tasks: Option<PathBuf>,
    #[arg(long, default_value_t = 0.99)]
    gamma: f64,
}

impl MoArgs {
    fn problems(&self, all_by_default: bool) -> Result<Vec<urlab::morl::MoProblem>> {
        use urlab::morl::MoProblem;
        match (&self.map, &self.tasks, &self.env) {
            (Some(map), Some(tasks), _) => Ok(vec![MoProblem::from_files(map, tasks)?]),
            (_, _, Some(env)) => Ok(vec![MoProblem::builtin(env)?]),
            _ if all_by_default => ["dst", "dst-concave", "four-room"]
                .iter()
                .map(|e| MoProblem::builtin(e))
                .collect(),
            _ => Err(Error::Input(
                "give --env NAME or --map FILE --tasks MO_FILE".into(),
            )),
        }
    }
}

fn parse_shard(text: &str) -> std::result::Result<(usize, usize), String> {
    let (i, n) = text
        .split_once('/')
        .ok_or_else(|| format!("{text:?}: expected i/n, e.g. 0/4"))?;
    let i: usize = i
        .trim()
        .parse()
        .map_err(|_| format!("{text:?}: shard index {i:?} is not a whole number"))?;
    let n: usize = n
        .trim()
        .parse()
        .map_err(|_| format!("{text:?}: shard count {n:?} is not a whole number"))?;
    if n == 0 || i >= n {
        return Err(format!("{text:?}: need 0 <= i < n"));
    }
    Ok((i, n))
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
        /// An ASCII map file ('#' wall, ' ' or '.' free); default the built-in four-room.
        #[arg(long)]
        map: Option<PathBuf>,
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
        /// An ASCII map file ('#' wall, ' ' or '.' free); default the built-in four-room.
        #[arg(long)]
        map: Option<PathBuf>,
        #[arg(long, default_value_t = 0.99)]
        gamma: f64,
        #[arg(long)]
        out: PathBuf,
    },
    /// Run the rows of Table 3 and/or 4 over seeds and write results/.
    Reproduce {
        #[command(flatten)]
        run: RunArgs,
        /// Print the plan and the profile's parameters, run nothing.
        #[arg(long)]
        dry_run: bool,
        /// Rerun the quick profile into a scratch directory and compare it with the committed
        /// results/quick/ byte for byte, measured times excepted (determinism check).
        #[arg(long)]
        check: bool,
        /// Run only shard i of n (e.g. 0/4) of the (row, seed) pairs; combine with `urlab merge`.
        #[arg(long, value_parser = parse_shard)]
        shard: Option<(usize, usize)>,
    },
    /// Merge the outputs of `reproduce --shard` runs (directories) into one set of results.
    Merge {
        #[command(flatten)]
        run: RunArgs,
        /// Shard output directories.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
    },
    /// Draw the figures (Pareto plots of Tables 3 and 4, successor-measure heatmaps) from the
    /// results in the output directory into <out>/figures/.
    Figures {
        #[command(flatten)]
        run: RunArgs,
    },
    /// Inference seconds per task for every implemented row (median over tasks, one seed),
    /// written to results/inference_cost.csv beside the paper's wall-clock column.
    Bench {
        #[command(flatten)]
        run: RunArgs,
    },
    /// List registered learners, inference phases and every valid (learner, inference) pair.
    List,
    /// Multi-objective runs (GPI-PD, GPI-LS, OLS, random weights) scored against the exact CCS:
    /// morl.csv, morl_runs.csv, morl.md and figures/{morl_eu,ccs}_<env>.svg in the output dir.
    Morl {
        #[command(flatten)]
        mo: MoArgs,
        /// Seeds (default: the profile's).
        #[arg(long)]
        seeds: Option<usize>,
        /// Environment steps per run (default: the profile's).
        #[arg(long)]
        steps: Option<usize>,
        /// quick | default | paper.
        #[arg(long, default_value = "default")]
        profile: String,
        /// Output directory (default: results/ for the default profile, results/<profile>/ otherwise).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// The exact convex coverage set as CSV: `point,v_<objective>...,w_<objective>...` (a weight
    /// where the vector is optimal). `--gamma 1` (episodic maps) writes the undiscounted Pareto
    /// front, with a weight on its CCS members and empty weights elsewhere.
    Ccs {
        #[command(flatten)]
        mo: MoArgs,
        #[arg(long)]
        out: PathBuf,
    },
}

/// The MDP: a map file, or the built-in four-room.
fn load_env(map: Option<&std::path::Path>) -> Result<GridWorld> {
    match map {
        Some(path) => Ok(GridWorld::from_map_file(path)?),
        None => Ok(GridWorld::four_room()),
    }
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
            map,
            out,
            gamma,
        } => {
            let env = load_env(map.as_deref())?;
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
            map,
            gamma,
            out,
        } => {
            let env = load_env(map.as_deref())?;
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
            run,
            dry_run,
            check,
            shard,
        } => {
            if check {
                return check_quick(&run);
            }
            for spec in run.specs(shard, !dry_run)? {
                let plan = Plan::build(spec)?;
                if dry_run {
                    print_plan(&plan);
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
            if !dry_run && shard.is_none() && run.table.is_none() {
                draw_figures(&run)?;
            }
        }
        Command::Figures { run } => {
            draw_figures(&run)?;
        }
        Command::Merge { run, shards } => {
            for spec in run.specs(None, false)? {
                let plan = Plan::build(spec)?;
                let records = lab::merge(&plan, &shards)?;
                println!(
                    "merged {} records into {}",
                    records.len(),
                    plan.raw_path().display()
                );
            }
        }
        Command::Bench { run } => {
            let scratch = std::env::temp_dir().join(format!("urlab-bench-{}", std::process::id()));
            let specs: Vec<RunSpec> = run
                .specs(None, true)?
                .into_iter()
                .map(|mut s| {
                    s.seeds = 1;
                    s.out_dir = scratch.clone();
                    s
                })
                .collect();
            let rows = lab::bench::measure(specs)?;
            let _ = std::fs::remove_dir_all(&scratch);
            let profile = Profile::by_name(&run.profile)?;
            let out = run
                .out
                .clone()
                .unwrap_or_else(|| default_out_dir(&profile))
                .join("inference_cost.csv");
            lab::bench::write(&out, &rows)?;
            for r in &rows {
                println!(
                    "table {} {:10} median {:.6} s/task over {} tasks (paper wall {:?} s)",
                    r.table, r.row, r.median_seconds_per_task, r.n_tasks, r.paper_wall_seconds
                );
            }
            println!("wrote {}", out.display());
        }
        Command::Morl {
            mo,
            seeds,
            steps,
            profile,
            out,
        } => {
            let profile = Profile::by_name(&profile)?;
            let mut params = profile.morl.clone();
            params.seeds = seeds.unwrap_or(params.seeds);
            params.steps = steps.unwrap_or(params.steps);
            let out = out.unwrap_or_else(|| default_out_dir(&profile));
            for path in lab::morl::run(mo.problems(true)?, &params, mo.gamma, &out)? {
                println!("wrote {}", path.display());
            }
        }
        Command::Ccs { mo, out } => {
            let problem = mo.problems(false)?.remove(0);
            write_atomic(&out, lab::morl::ccs_csv(&problem, mo.gamma)?.as_bytes())?;
            println!("wrote {}", out.display());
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

fn draw_figures(run: &RunArgs) -> Result<()> {
    let profile = Profile::by_name(&run.profile)?;
    let dir = run.out.clone().unwrap_or_else(|| default_out_dir(&profile));
    for path in lab::figures::write_all(&dir, &profile, run.gamma)? {
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn print_plan(plan: &Plan) {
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
}

/// `reproduce --check`: the quick profile, rerun from scratch, must reproduce the committed
/// results/quick/ tables outside measured times.
fn check_quick(run: &RunArgs) -> Result<()> {
    let committed = run
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results/quick"));
    let scratch = std::env::temp_dir().join(format!("urlab-check-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    let quick = RunArgs {
        profile: "quick".into(),
        out: Some(scratch.clone()),
        seeds: None,
        ..run.clone()
    };
    for spec in quick.specs(None, true)? {
        let plan = Plan::build(spec)?;
        let fresh = lab::run(&plan)?;
        let path = committed.join(format!("table{}.csv", plan.spec.table));
        let expected = lab::report::read_raw(&path)?;
        if expected.is_empty() {
            return Err(Error::Input(format!(
                "{}: no committed quick results to check against",
                path.display()
            )));
        }
        lab::report::compare_deterministic(&expected, &fresh, &path.display().to_string())?;
        println!("{}: reproduced ({} records)", path.display(), fresh.len());
    }
    let _ = std::fs::remove_dir_all(&scratch);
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
