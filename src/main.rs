//! The `urlab` command line.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use urlab::env::Slip;
use urlab::error::{Error, Result};
use urlab::lab::tables::TableId;
use urlab::lab::{self, Plan, RepCache, RunSpec};
use urlab::morl::MoProblem;
use urlab::profile::Profile;
use urlab::tasks;

#[derive(Parser)]
#[command(
    name = "urlab",
    version,
    about = "Compare unsupervised RL algorithms through the successor measures they approximate"
)]
struct Cli {
    /// Worker threads for the (learner, seed) groups (default: all cores). Results do not
    /// depend on it.
    #[arg(long, global = true)]
    jobs: Option<usize>,
    #[command(subcommand)]
    command: Command,
}

/// What to run: shared by `reproduce`, `merge`, `figures` and `bench`.
#[derive(clap::Args, Clone)]
struct RunArgs {
    /// Which tables: 3, 4, beyond, or a comma-separated list (default: 3,4).
    #[arg(long, value_delimiter = ',')]
    table: Option<Vec<String>>,
    /// Seeds per row (default: the profile's).
    #[arg(long)]
    seeds: Option<usize>,
    /// A built-in profile (quick | default | paper: profiles/<name>.toml) or a profile file.
    #[arg(long, default_value = "default")]
    profile: String,
    /// Override one profile key, e.g. `--set fb.steps=5000` (repeatable; `none` switches an
    /// optional value off, e.g. `--set fb.train_gamma=none`).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    set: Vec<String>,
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
    /// Run only these rows (comma-separated labels of any requested table, e.g. SF,PSM+FF);
    /// default every row.
    #[arg(long, value_delimiter = ',')]
    rows: Option<Vec<String>>,
    /// A map: an ASCII map file ('#' wall, ' ' or '.' free) or four-room:N (N odd, 11..=39);
    /// default the built-in four-room.
    #[arg(long)]
    map: Option<PathBuf>,
    /// Slip preset of the dynamics: none, sps1999, frozenlake, aima, or a probability p
    /// (the profile key `[env] slip`; default the profile's, deterministic).
    #[arg(long, value_parser = parse_slip)]
    slip: Option<Slip>,
}

impl RunArgs {
    fn tables(&self) -> Result<Vec<TableId>> {
        match &self.table {
            None => Ok(vec![TableId::Three, TableId::Four]),
            Some(names) => names
                .iter()
                .map(|n| {
                    TableId::parse(n).ok_or_else(|| {
                        Error::param(
                            "reproduce",
                            "table",
                            format!("{n:?} is not a table; use 3, 4 or beyond"),
                        )
                    })
                })
                .collect(),
        }
    }

    /// The profile with every `--set` applied (validated when the spec is).
    fn profile(&self) -> Result<Profile> {
        let mut profile = Profile::by_name(&self.profile)?;
        for s in &self.set {
            profile.set(s)?;
        }
        if let Some(slip) = self.slip {
            profile.set(&format!("env.slip={slip}"))?;
        }
        Ok(profile)
    }

    fn out_dir(&self, profile: &Profile) -> PathBuf {
        self.out.clone().unwrap_or_else(|| default_out_dir(profile))
    }

    /// The validated spec of every requested table (one plan covers them all).
    fn spec(
        &self,
        shard: Option<(usize, usize)>,
        show_progress: bool,
        fresh: bool,
    ) -> Result<RunSpec> {
        let profile = self.profile()?;
        let spec = RunSpec {
            tables: self.tables()?,
            seeds: self.seeds.unwrap_or(profile.seeds),
            out_dir: self.out_dir(&profile),
            profile,
            gamma: self.gamma,
            goal_csv: self.goal_tasks.clone(),
            rni_csv: self.rni_tasks.clone(),
            show_progress,
            shard,
            rows: self.rows.clone(),
            map: self.map.clone(),
            fresh,
        };
        spec.validate()?;
        Ok(spec)
    }
}

/// Where `reproduce` computes by default: `runs/<profile>/` (not committed), compared at the
/// end with the committed results of the profile ([`default_out_dir`]).
fn run_dir(profile: &Profile) -> PathBuf {
    PathBuf::from("runs").join(&profile.name)
}

/// Most worker threads `--jobs` accepts.
const MAX_JOBS: usize = 256;

/// The committed results of a profile (and the default output of every command but
/// `reproduce`): results/ for the default profile, results/<profile>/ otherwise.
fn default_out_dir(profile: &Profile) -> PathBuf {
    if profile.name == "default" {
        PathBuf::from("results")
    } else {
        PathBuf::from("results").join(&profile.name)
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
    fn problems(&self, all_by_default: bool) -> Result<Vec<MoProblem>> {
        MoProblem::select(
            self.map.as_deref(),
            self.tasks.as_deref(),
            self.env.as_deref(),
            all_by_default,
        )
    }
}

fn parse_slip(text: &str) -> std::result::Result<Slip, String> {
    text.parse()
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
    /// Regenerate the committed task suites (tasks/goal.csv, tasks/rni.csv) byte for byte;
    /// with --tuning the tuning suites instead (tasks/tuning/: three_rooms.txt, goal.csv on that
    /// map, rni.csv from a disjoint seed range), which share no task with the tables.
    Tasks {
        /// Output directory (default `tasks`, or `tasks/tuning` with --tuning).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Write the tuning suites.
        #[arg(long)]
        tuning: bool,
    },
    /// Exact optimal values: per task, free state and action, Q* and whether the action is optimal.
    Oracle(OracleArgs),
    /// The exact successor measure M^pi as CSV (header `s,a,0,...,S-1`; rows s*5 + a).
    Measure(MeasureArgs),
    /// Bring your own learner: score a policy array (NPY, shape (T, S, 5), one policy per task
    /// of the suite, or (S, 5) for every task) with the lab's exact scorer into a record of
    /// <out>/<table>.csv, with the provenance of the profile's rows.
    Score(ScoreArgs),
    /// Collect the dataset of a profile's [data] section for one seed, write it as CSV
    /// (`s,a,next,episode`) and print its coverage measures (CSV, goal and RNI suites).
    Data(DataArgs),
    /// Write the ASCII of a map spec (four-room:N, N odd 11..=39, or a map file) to --out.
    Map {
        /// four-room, four-room:N or an ASCII map file.
        #[arg(long)]
        map: String,
        #[arg(long)]
        out: PathBuf,
    },
    /// Run the rows of the requested tables over seeds into runs/<profile>/ (or --out), then
    /// compare every record with the committed results (results/, results/<profile>/), writing
    /// any differences to <out>/differences.csv. An interrupted run resumes (its journal
    /// <out>/.journal); a finished one has nothing to do unless --fresh.
    Reproduce(ReproduceArgs),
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
    /// Ablations of the successor-measure families' training choices (train_gamma, sweeps,
    /// PSM centre, FB ortho weight), each on and off over the run's seeds: <out>/ablations.md.
    Ablate {
        #[command(flatten)]
        run: RunArgs,
    },
    /// List registered learners, inference phases and every valid (learner, inference) pair.
    List {
        /// Print the README's family table (Markdown, generated from the registry) instead.
        #[arg(long)]
        markdown: bool,
    },
    /// Multi-objective runs (GPI-PD, GPI-LS, OLS, random weights) scored against the exact CCS:
    /// morl.csv, morl_runs.csv, morl.md and figures/{morl_eu,ccs}_<env>.svg in the output dir.
    Morl(MorlArgs),
    /// The exact convex coverage set as CSV: `point,v_<objective>...,w_<objective>...` (a weight
    /// where the vector is optimal). `--gamma 1` (episodic maps) writes the undiscounted Pareto
    /// front, with a weight on its CCS members and empty weights elsewhere.
    Ccs {
        #[command(flatten)]
        mo: MoArgs,
        #[arg(long)]
        out: PathBuf,
    },
    /// The settings sweep: every cell of a grid file (sweeps/settings.toml) run as its own
    /// lab run into <out>/<cell>/, then IQM [95% CI] statistics and figures against each axis
    /// (<out>/summary.csv, settings.md, figures/). Finished cells are skipped unless --fresh.
    Sweep(SweepArgs),
}

#[derive(clap::Args)]
struct OracleArgs {
    /// A task-suite CSV (header `task,0,...,S-1`, then name and r(s) per row).
    #[arg(long)]
    tasks: PathBuf,
    /// A map: an ASCII map file ('#' wall, ' ' or '.' free) or four-room:N (N odd,
    /// 11..=39); default the built-in four-room.
    #[arg(long)]
    map: Option<PathBuf>,
    /// Slip preset of the dynamics: none, sps1999, frozenlake, aima, or a probability p.
    #[arg(long, value_parser = parse_slip, default_value = "none")]
    slip: Slip,
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 0.99)]
    gamma: f64,
    /// csv, or npy: Q* of shape (T, S, 5) in OUT and the optimal-action mask (0/1, same
    /// shape) in OUT with .npy replaced by .optimal.npy.
    #[arg(long, default_value = "csv")]
    format: String,
}

#[derive(clap::Args)]
struct MeasureArgs {
    /// `uniform`, a policy NPY file (`.npy`, shape (S, 5)) or a policy CSV (`s,0,1,2,3,4`
    /// header, then the state and 5 probabilities per row).
    #[arg(long, default_value = "uniform")]
    policy: String,
    /// A map: an ASCII map file ('#' wall, ' ' or '.' free) or four-room:N (N odd,
    /// 11..=39); default the built-in four-room.
    #[arg(long)]
    map: Option<PathBuf>,
    /// Slip preset of the dynamics: none, sps1999, frozenlake, aima, or a probability p.
    #[arg(long, value_parser = parse_slip, default_value = "none")]
    slip: Slip,
    #[arg(long, default_value_t = 0.99)]
    gamma: f64,
    #[arg(long)]
    out: PathBuf,
    /// csv, or npy: M^pi of shape (S*5, S), row s*5 + a.
    #[arg(long, default_value = "csv")]
    format: String,
}

#[derive(clap::Args)]
struct ScoreArgs {
    /// The policy array (.npy).
    #[arg(long)]
    policies: PathBuf,
    /// Row name (also the learner column; the inference column is `byo`).
    #[arg(long)]
    name: String,
    /// goal or rni (the profile's subset of it).
    #[arg(long, default_value = "goal")]
    suite: String,
    /// 3, 4 or beyond.
    #[arg(long, default_value = "beyond")]
    table: String,
    /// The seed column of the record.
    #[arg(long, default_value_t = 0)]
    seed: usize,
    /// A built-in profile (quick | default | paper) or a profile file.
    #[arg(long, default_value = "default")]
    profile: String,
    #[arg(long, default_value_t = 0.99)]
    gamma: f64,
    /// The fingerprint of the suite the policies were computed for (e.g. Python's
    /// `urlab.tasks.goal().fingerprint`); it must match the suite's.
    #[arg(long)]
    fingerprint: Option<String>,
    /// Output directory of the table.
    #[arg(long, default_value = "results/byo")]
    out: PathBuf,
    /// An ASCII map file; default the built-in four-room.
    #[arg(long)]
    map: Option<PathBuf>,
    /// Use this goal suite CSV instead of the built-in one.
    #[arg(long)]
    goal_tasks: Option<PathBuf>,
    /// Use this RNI suite CSV instead of the committed one.
    #[arg(long)]
    rni_tasks: Option<PathBuf>,
}

#[derive(clap::Args)]
struct DataArgs {
    /// A built-in profile (quick | default | paper) or a profile file.
    #[arg(long, default_value = "default")]
    profile: String,
    /// Override one profile key, e.g. `--set data.kind=random-walk` (repeatable).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    set: Vec<String>,
    /// The run seed whose dataset to collect.
    #[arg(long, default_value_t = 0)]
    seed: usize,
    /// An ASCII map file ('#' wall, ' ' or '.' free); default the built-in four-room.
    #[arg(long)]
    map: Option<PathBuf>,
    #[arg(long, default_value_t = 0.99)]
    gamma: f64,
    /// Slip preset of the dynamics: none, sps1999, frozenlake, aima, or a probability p
    /// (the profile key `[env] slip`; default the profile's, deterministic).
    #[arg(long, value_parser = parse_slip)]
    slip: Option<Slip>,
    #[arg(long)]
    out: PathBuf,
}

#[derive(clap::Args)]
struct ReproduceArgs {
    #[command(flatten)]
    run: RunArgs,
    /// Print the plan (stderr) and the resolved profile as TOML (stdout), run nothing.
    #[arg(long)]
    dry_run: bool,
    /// Rerun the quick profile into a scratch directory and compare it with the committed
    /// results/quick/ byte for byte, measured times excepted (determinism check).
    #[arg(long)]
    check: bool,
    /// Run only shard i of n (e.g. 0/4) of the (learner, seed) groups; combine with `urlab merge`.
    #[arg(long, value_parser = parse_shard)]
    shard: Option<(usize, usize)>,
    /// Ignore the results in the output directory and recompute every selected row
    /// (default: finish what an interrupted run left, keep what is done).
    #[arg(long)]
    fresh: bool,
}

#[derive(clap::Args)]
struct MorlArgs {
    #[command(flatten)]
    mo: MoArgs,
    /// Seeds (default: the profile's).
    #[arg(long)]
    seeds: Option<usize>,
    /// Environment steps per run (default: the profile's).
    #[arg(long)]
    steps: Option<usize>,
    /// A built-in profile (quick | default | paper) or a profile file (its [morl] section).
    #[arg(long, default_value = "default")]
    profile: String,
    /// Output directory (default: results/ for the default profile, results/<profile>/ otherwise).
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(clap::Args)]
struct SweepArgs {
    /// The grid file.
    grid: PathBuf,
    /// Run only these cells (comma-separated names); the report covers every finished cell.
    #[arg(long, value_delimiter = ',')]
    cells: Option<Vec<String>>,
    /// Output directory.
    #[arg(long, default_value = "results/settings")]
    out: PathBuf,
    /// Rerun the selected cells even when they have finished.
    #[arg(long)]
    fresh: bool,
    /// Only write the report from the finished cells; run nothing.
    #[arg(long)]
    report: bool,
    /// A notes template whose `{{cell|row|suite|metric|field}}` placeholders are filled from
    /// the summary, rendered into <out>/NOTES.md.
    #[arg(long)]
    notes: Option<PathBuf>,
    #[arg(long, default_value_t = 0.99)]
    gamma: f64,
}

/// Writes text to stdout; a closed pipe (`urlab list | head -1`) ends the process quietly,
/// any other write error (a full disk) ends it with exit status 1 and a message on stderr.
fn out(text: &str) {
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    match stdout
        .write_all(text.as_bytes())
        .and_then(|()| stdout.flush())
    {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => std::process::exit(0),
        Err(e) => {
            let _ = writeln!(std::io::stderr(), "urlab: writing to stdout: {e}");
            std::process::exit(1);
        }
    }
}

/// Writes a line to stdout ([`out`]).
fn say(line: &str) {
    out(&format!("{line}\n"));
}

fn run(cli: Cli) -> Result<()> {
    if let Some(jobs) = cli.jobs {
        set_jobs(jobs)?;
    }
    match cli.command {
        Command::Tasks { out, tuning } => write_tasks(out, tuning),
        Command::Oracle(a) => a.run(),
        Command::Sweep(a) => a.run(),
        Command::Measure(a) => a.run(),
        Command::Score(a) => a.run(),
        Command::Data(a) => a.run(),
        Command::Map { map, out } => write_map(&map, &out),
        Command::Reproduce(a) => a.run(),
        Command::Figures { run } => {
            let plan = Plan::build(run.spec(None, false, false)?)?;
            lab::figures::check_results(&plan)?;
            draw_figures(&plan, &RepCache::new())
        }
        Command::Merge { run, shards } => merge(&run, &shards),
        Command::Bench { run } => bench(&run),
        Command::Ablate { run } => ablate(&run),
        Command::Morl(a) => a.run(),
        Command::Ccs { mo, out } => {
            let problem = mo.problems(false)?.remove(0);
            lab::morl::write_ccs(&out, &problem, mo.gamma)?;
            say(&format!("wrote {}", out.display()));
            Ok(())
        }
        Command::List { markdown } => {
            let lines = if markdown {
                urlab::registry::markdown_table()
                    .lines()
                    .map(String::from)
                    .collect()
            } else {
                lab::describe::registries()
            };
            for line in lines {
                say(&line);
            }
            Ok(())
        }
    }
}

/// `--jobs`: the size of the global thread pool.
fn set_jobs(jobs: usize) -> Result<()> {
    if jobs == 0 || jobs > MAX_JOBS {
        return Err(Error::param(
            "urlab",
            "jobs",
            format!("{jobs} is not in 1..={MAX_JOBS}"),
        ));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build_global()
        .map_err(|e| Error::Failed(format!("thread pool: {e}")))
}

/// `urlab tasks`: the committed suites, or the tuning suites.
fn write_tasks(out: Option<PathBuf>, tuning: bool) -> Result<()> {
    if !tuning {
        let (goal, rni) = tasks::write_committed(&out.unwrap_or_else(|| "tasks".into()))?;
        say(&format!("wrote {} and {}", goal.display(), rni.display()));
        return Ok(());
    }
    let dir = out.unwrap_or_else(|| PathBuf::from("tasks").join("tuning"));
    std::fs::create_dir_all(&dir).map_err(|e| Error::Input(format!("{}: {e}", dir.display())))?;
    let paths = tasks::write_tuning(&dir)?;
    let names: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
    say(&format!("wrote {}", names.join(", ")));
    Ok(())
}

impl OracleArgs {
    fn run(self) -> Result<()> {
        let format = lab::export::Format::parse(&self.format)?;
        let n = lab::export::oracle(
            &self.tasks,
            self.map.as_deref(),
            self.slip,
            self.gamma,
            &self.out,
            format,
        )?;
        say(&format!("wrote {} ({n} tasks)", self.out.display()));
        Ok(())
    }
}

impl SweepArgs {
    fn run(self) -> Result<()> {
        let g = lab::sweep::Grid::load(&self.grid)?;
        let selected = g.select(self.cells.as_deref())?;
        if !self.report {
            let t0 = std::time::Instant::now();
            lab::sweep::run(&g, &selected, &self.out, self.gamma, self.fresh, true, say)?;
            say(&format!("sweep: {:.1}s", t0.elapsed().as_secs_f64()));
        }
        let title = format!("Settings sweep ({})", self.grid.display());
        let notes = self.notes.as_deref();
        let mut written = lab::sweep::report(&g, &self.out, &title, self.gamma, notes)?;
        written.extend(lab::regret::write(&g, &self.out, self.gamma)?);
        for f in written {
            say(&format!("wrote {}", f.display()));
        }
        Ok(())
    }
}

impl MeasureArgs {
    fn run(self) -> Result<()> {
        let format = lab::export::Format::parse(&self.format)?;
        let map = self.map.as_deref();
        lab::export::measure(&self.policy, map, self.slip, self.gamma, &self.out, format)?;
        say(&format!("wrote {}", self.out.display()));
        Ok(())
    }
}

impl ScoreArgs {
    fn run(self) -> Result<()> {
        let table = TableId::parse(&self.table).ok_or_else(|| {
            Error::param(
                "score",
                "table",
                format!("{:?} is not a table; use 3, 4 or beyond", self.table),
            )
        })?;
        let spec = lab::byo::ByoSpec {
            name: self.name,
            suite: self.suite,
            table,
            profile: Profile::by_name(&self.profile)?,
            gamma: self.gamma,
            seed: self.seed,
            out_dir: self.out,
            map: self.map,
            goal_csv: self.goal_tasks,
            rni_csv: self.rni_tasks,
            fingerprint: self.fingerprint,
        };
        let (path, r, _) = lab::byo::run(&spec, &self.policies)?;
        say(&format!(
            "{} seed {} on {} ({} tasks): accuracy {:.4}, normalised return {:.4}; wrote {}",
            r.row,
            r.seed,
            r.suite,
            r.n_tasks,
            r.accuracy.unwrap_or(f64::NAN),
            r.normalised_return.unwrap_or(f64::NAN),
            path.display()
        ));
        Ok(())
    }
}

impl DataArgs {
    fn run(self) -> Result<()> {
        let mut p = Profile::by_name(&self.profile)?;
        for s in &self.set {
            p.set(s)?;
        }
        if let Some(slip) = self.slip {
            p.set(&format!("env.slip={slip}"))?;
        }
        let map = self.map.as_deref();
        let text = lab::data_cmd::run(&p, map, self.seed, self.gamma, &self.out)?;
        print!("{text}");
        say(&format!("wrote {}", self.out.display()));
        Ok(())
    }
}

/// `urlab map`: the ASCII of a map spec.
fn write_map(map: &str, out: &std::path::Path) -> Result<()> {
    let env = lab::export::map(map, out)?;
    say(&format!(
        "wrote {} ({}x{}, {} free cells)",
        out.display(),
        env.rows(),
        env.cols(),
        env.free_states().len()
    ));
    Ok(())
}

impl ReproduceArgs {
    fn run(self) -> Result<()> {
        if self.check {
            return check_quick(&self.run);
        }
        let t0 = std::time::Instant::now();
        let plan_clock = lab::cost::Clock::start();
        let mut spec = self.run.spec(self.shard, !self.dry_run, self.fresh)?;
        if self.run.out.is_none() {
            spec.out_dir = run_dir(&spec.profile);
        }
        let plan = Plan::build(spec)?;
        let plan_s = plan_clock.seconds();
        if self.dry_run {
            print_plan(&plan);
            out(&urlab::registry::profile_toml(&plan.spec.profile)?);
            return Ok(());
        }
        reproduce(&plan, plan_s, t0)
    }
}

/// `urlab merge`: shard outputs into one set of results.
fn merge(run: &RunArgs, shards: &[PathBuf]) -> Result<()> {
    let plan = Plan::build(run.spec(None, false, false)?)?;
    let results = lab::merge(&plan, shards)?;
    for (id, records) in &results.tables {
        say(&format!(
            "merged {} records into {}",
            records.len(),
            plan.raw_path(*id).display()
        ));
    }
    Ok(())
}

/// `urlab bench`: inference seconds per task of every implemented row.
fn bench(run: &RunArgs) -> Result<()> {
    let (out, rows) = lab::bench::run(run.spec(None, true, true)?)?;
    for r in &rows {
        say(&format!(
            "table {} {:10} median {:.6} s/task over {} tasks (paper wall {:?} s)",
            r.table, r.row, r.median_seconds_per_task, r.n_tasks, r.paper_wall_seconds
        ));
    }
    say(&format!("wrote {}", out.display()));
    Ok(())
}

/// `urlab ablate`: every ablation on the rows it affects.
fn ablate(run: &RunArgs) -> Result<()> {
    if run.rows.is_some() {
        return Err(Error::param(
            "ablate",
            "rows",
            "ablate runs every ablation on the rows it affects; --rows is not supported",
        ));
    }
    let spec = run.spec(None, true, false)?;
    let path = lab::ablations::run(&spec)?;
    say(&format!("wrote {}", path.display()));
    Ok(())
}

impl MorlArgs {
    fn run(self) -> Result<()> {
        let profile = Profile::by_name(&self.profile)?;
        let mut params: urlab::morl::gpi_ls::MorlParams = profile.section("morl")?;
        params.seeds = self.seeds.unwrap_or(params.seeds);
        params.steps = self.steps.unwrap_or(params.steps);
        let out = self.out.unwrap_or_else(|| default_out_dir(&profile));
        for path in lab::morl::run(self.mo.problems(true)?, &params, self.mo.gamma, &out)? {
            say(&format!("wrote {}", path.display()));
        }
        Ok(())
    }
}

fn draw_figures(plan: &Plan, cache: &RepCache) -> Result<()> {
    for line in lab::figures::write_all(plan, cache)? {
        say(&line);
    }
    Ok(())
}

/// `urlab reproduce`: runs the plan (resuming an interrupted run, or saying there is nothing
/// to do), draws the figures, writes `cost.csv` and prints where the time went, then compares
/// every record with the committed results of the profile.
fn reproduce(plan: &Plan, plan_s: f64, t0: std::time::Instant) -> Result<()> {
    let out_dir = &plan.spec.out_dir;
    // Read before the run: the run may write into the committed directory itself.
    let committed = lab::check::committed_for(plan, &default_out_dir(&plan.spec.profile));
    let cache = RepCache::new();
    let results = lab::run(plan, &cache)?;
    if results.nothing_to_do {
        say(&format!(
            "{}: nothing to do, every selected record of this run is already there; --fresh recomputes them",
            out_dir.display()
        ));
        return Ok(());
    }
    for t in &plan.tables {
        say(&format!(
            "wrote {} and its summary",
            plan.raw_path(t.id).display()
        ));
    }
    say(&format!(
        "{} trainings, {:.1}s",
        cache.trainings().len(),
        t0.elapsed().as_secs_f64()
    ));
    let both = [TableId::Three, TableId::Four]
        .iter()
        .all(|t| plan.table(*t).is_some());
    let t_fig = lab::cost::Clock::start();
    if plan.spec.shard.is_none() && both {
        draw_figures(plan, &cache)?;
    }
    let figures_s = t_fig.seconds();
    let mut cost = results.cost.clone();
    cost.push(lab::cost::part("plan", plan_s));
    cost.push(lab::cost::part("figures", figures_s));
    cost.push(lab::cost::whole_run(t0.elapsed().as_secs_f64()));
    lab::cost::write(out_dir, &cost)?;
    for line in lab::cost::summary(&cost) {
        say(&line);
    }
    say(&format!("wrote {}", lab::cost::path(out_dir).display()));
    let diff_path = out_dir.join("differences.csv");
    match committed {
        Ok(committed) => {
            let c = lab::check::compare_run(&committed, &results)?;
            let origin: Vec<String> = committed
                .iter()
                .map(|(_, p, _)| p.display().to_string())
                .collect();
            if c.differences.is_empty() {
                let _ = std::fs::remove_file(&diff_path);
                say(&format!("{} (committed {})", c.line(), origin.join(", ")));
            } else {
                lab::check::write_differences(&diff_path, &c.differences)?;
                say(&format!(
                    "{} (committed {}); {} differences written to {}:",
                    c.line(),
                    origin.join(", "),
                    c.differences.len(),
                    diff_path.display()
                ));
                for line in lab::check::describe(&c.differences, 10) {
                    say(&line);
                }
            }
        }
        Err(why) => say(&format!("not compared with committed results: {why}")),
    }
    Ok(())
}

/// The plan on stderr, so that `--dry-run`'s stdout is the resolved profile alone (TOML).
fn print_plan(plan: &Plan) {
    use std::io::Write;
    let mut err = std::io::stderr().lock();
    for line in lab::describe::plan(plan) {
        let _ = writeln!(err, "{line}");
    }
}

/// `reproduce --check`: the quick profile, rerun from scratch, must reproduce the committed
/// results/quick/ (or --out) tables outside measured times ([`lab::check::reproduces`]).
fn check_quick(run: &RunArgs) -> Result<()> {
    let committed = run
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results/quick"));
    let quick = RunArgs {
        profile: "quick".into(),
        out: None,
        seeds: None,
        ..run.clone()
    };
    lab::check::reproduces(quick.spec(None, true, true)?, &committed, say)
}

/// glibc returns large freed blocks to the kernel (blocks above the mmap threshold are unmapped,
/// the heap top is trimmed), so a training loop that allocates its batch matrices every step
/// pays a page fault and a page clear per page, every step (measured in `results/README.md`,
/// "Cost of the main job"). Raising both thresholds keeps freed memory for reuse; results are
/// unchanged (allocation does not touch values).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn keep_freed_memory() {
    // glibc's largest mmap threshold (32 MiB on 64-bit); keep up to 1 GiB free at the heap top.
    const MMAP: libc::c_int = 32 << 20;
    const TRIM: libc::c_int = 1 << 30;
    // SAFETY: mallopt only sets allocator tunables; called before any other thread exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP);
        libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn keep_freed_memory() {}

fn main() -> ExitCode {
    keep_freed_memory();
    faer::set_global_parallelism(faer::Par::Seq);
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            use std::io::Write;
            let _ = writeln!(std::io::stderr(), "urlab: {e}");
            if e.is_bad_input() {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
