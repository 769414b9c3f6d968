//! The Slurm executor on a real single-node Slurm (`scripts/slurm/local-cluster.sh`): a small
//! calibration design (900-particle heaps) sent through `sbatch` gives the local executor's
//! results bit for bit; a task killed mid-run is resubmitted and the batch completes; a driver
//! killed and started again finishes without running any case twice.
//!
//! Needs Debian's `slurm-wlm` and `munge` (`.ci/run` installs them). Where they are missing the
//! test says so and passes, unless `SUBSOIL_REQUIRE_SLURM=1` (set by `.ci/run`).

mod common;

use common::{root, small_cbsa};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

fn tmp(name: &str) -> PathBuf {
    common::tmp("slurm", name)
}

/// The local cluster, stopped when dropped.
struct Cluster {
    dir: PathBuf,
    conf: String,
}

impl Cluster {
    fn start(name: &str) -> Option<Cluster> {
        let installed = ["sbatch", "slurmctld", "slurmd", "munged"].iter().all(|c| {
            Command::new("sh")
                .args(["-c", &format!("command -v {c}")])
                .output()
                .is_ok_and(|o| o.status.success())
        });
        if !installed {
            assert!(
                std::env::var("SUBSOIL_REQUIRE_SLURM").as_deref() != Ok("1"),
                "SUBSOIL_REQUIRE_SLURM=1 but Slurm is not installed (apt-get install -y \
                 slurm-wlm munge)"
            );
            eprintln!("Slurm is not installed: the Slurm executor test is skipped");
            return None;
        }
        let dir = tmp(name);
        let out = Command::new(root().join("scripts/slurm/local-cluster.sh"))
            .arg("start")
            .env("SUBSOIL_SLURM_DIR", &dir)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(
            out.status.success(),
            "the local cluster did not start: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let conf = text
            .trim()
            .strip_prefix("export SLURM_CONF=")
            .expect("start prints the export line")
            .to_string();
        Some(Cluster { dir, conf })
    }

    fn squeue(&self) -> String {
        let out = Command::new("squeue")
            .args(["-h", "-o", "%i %T"])
            .env("SLURM_CONF", &self.conf)
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout).into_owned()
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new(root().join("scripts/slurm/local-cluster.sh"))
            .arg("stop")
            .env("SUBSOIL_SLURM_DIR", &self.dir)
            .output();
    }
}

/// A calibration of the plough pan's surface energy from two "measured" angles: three levels,
/// one seed each, one verification run, on small heaps.
fn write_inputs(dir: &Path) -> (PathBuf, PathBuf) {
    let mut funnel: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("calibration/funnel.json")).unwrap(),
    )
    .unwrap();
    funnel["particles"] = 900.into();
    funnel["time_limit_s"] = 4.0.into();
    funnel["funnel"]["orifice_height_diameters"] = 20.0.into();
    funnel["repose"]["bin_width_diameters"] = 0.5.into();
    funnel["save_plot"] = false.into();
    funnel["save_vtk"] = false.into();
    let funnel_path = dir.join("funnel.json");
    std::fs::write(&funnel_path, funnel.to_string()).unwrap();
    let spec = serde_json::json!({
        "soil_model": root().join("calibration/table1.json"),
        "layer": "plough_pan",
        "measured": { "repeats_deg": [45.0, 47.0] },
        "factors": [ { "name": "soil_soil.surface_energy_j_m2", "low": 2.5, "high": 5.0 } ],
        "design": { "type": "levels", "levels": 3 },
        "seeds_per_run": 1,
        "verification_seeds": 1,
        "seed": 5
    });
    let spec_path = dir.join("calibration.json");
    std::fs::write(&spec_path, spec.to_string()).unwrap();
    (spec_path, funnel_path)
}

fn calibrate(dir: &Path, cache: &str, slurm: Option<(&Cluster, &Path)>) -> Command {
    let (spec, funnel) = (dir.join("calibration.json"), dir.join("funnel.json"));
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_subsoil"));
    cmd.arg("calibrate")
        .arg(&spec)
        .arg("--json")
        .arg("--funnel")
        .arg(&funnel)
        .arg("--cache")
        .arg(dir.join(cache))
        .arg("--out")
        .arg(dir.join(format!("out-{cache}")))
        .env("RAYON_NUM_THREADS", "2");
    if let Some((cluster, config)) = slurm {
        cmd.arg("--executor")
            .arg("slurm")
            .arg("--slurm-config")
            .arg(config)
            .env("SLURM_CONF", &cluster.conf);
    }
    cmd
}

/// The numbers of a calibration that must agree bit for bit: solution, verification and
/// ANOVA of its JSON summary, and every design run's seed, settings and angle (not whether it
/// came from the cache: a cluster's results reach the method through the cache).
fn numbers(out: &Output, dir: &Path, cache: &str) -> serde_json::Value {
    assert!(
        out.status.success(),
        "calibrate failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let design = std::fs::read_to_string(dir.join(format!("out-{cache}/design.csv"))).unwrap();
    let rows: Vec<String> = design
        .lines()
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            // Every column but `cached` (the second last).
            [&c[..c.len() - 2], &c[c.len() - 1..]].concat().join(",")
        })
        .collect();
    serde_json::json!({
        "solution": v["solution"],
        "verification": v["verification"],
        "anova": v["anova"],
        "design": rows,
    })
}

/// Waits until a task of a job array is running; its `job_task` id.
fn running_task(cluster: &Cluster, driver: &mut Child) -> Option<String> {
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(120) {
        if let Some(line) = cluster.squeue().lines().find(|l| l.ends_with("RUNNING")) {
            return line.split_whitespace().next().map(str::to_string);
        }
        if driver.try_wait().unwrap().is_some() {
            return None;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    None
}

#[test]
fn slurm_gives_the_local_bits_and_survives_a_killed_task_and_a_killed_driver() {
    let Some(cluster) = Cluster::start("cluster-calibration") else {
        return;
    };
    let dir = tmp("work");
    write_inputs(&dir);
    let config = dir.join("slurm.json");
    std::fs::write(
        &config,
        r#"{"partition": "local", "time_limit_minutes": 10, "poll_interval_s": 0.3}"#,
    )
    .unwrap();
    let local = numbers(
        &calibrate(&dir, "local", None).output().unwrap(),
        &dir,
        "local",
    );
    assert!(local["solution"].is_object(), "{local}");

    // 1. Through sbatch: the same bits.
    let slurm = numbers(
        &calibrate(&dir, "slurm", Some((&cluster, &config)))
            .output()
            .unwrap(),
        &dir,
        "slurm",
    );
    assert_eq!(slurm, local);

    // 2. One task killed while it runs: resubmitted, and the batch completes with the same bits.
    let mut driver = calibrate(&dir, "killed-task", Some((&cluster, &config)))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let task = running_task(&cluster, &mut driver).expect("a task runs");
    std::thread::sleep(Duration::from_millis(500));
    let cancelled = Command::new("scancel")
        .arg(&task)
        .env("SLURM_CONF", &cluster.conf)
        .status()
        .unwrap();
    assert!(cancelled.success());
    let out = driver.wait_with_output().unwrap();
    assert_eq!(numbers(&out, &dir, "killed-task"), local);
    let jobs: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("killed-task/slurm/jobs.json")).unwrap(),
    )
    .unwrap();
    // The design's array, the resubmission of the killed case, the verification's array.
    assert!(jobs["jobs"].as_array().unwrap().len() >= 3, "{jobs}");

    // 3. The driver killed while its array runs, then started again: it waits for the array it
    // had submitted and submits nothing that finished or still ran, so no case runs twice.
    let mut driver = calibrate(&dir, "killed-driver", Some((&cluster, &config)))
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    running_task(&cluster, &mut driver).expect("a task runs");
    driver.kill().unwrap();
    driver.wait().unwrap();
    let again = calibrate(&dir, "killed-driver", Some((&cluster, &config)))
        .output()
        .unwrap();
    assert_eq!(numbers(&again, &dir, "killed-driver"), local);
    let work = dir.join("killed-driver/slurm");
    let tasks = std::fs::read_dir(work.join("logs")).unwrap().count();
    let cases = std::fs::read_dir(work.join("cases")).unwrap().count();
    assert_eq!(tasks, cases, "every case ran once");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_cluster_input_is_refused_before_anything_is_submitted() {
    let dir = tmp("bad");
    write_inputs(&dir);
    // Stand-ins for Slurm's commands that fail loudly if anything calls them.
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    for c in ["sbatch", "squeue"] {
        let p = bin.join(c);
        std::fs::write(&p, "#!/bin/sh\necho called >&2\nexit 99\n").unwrap();
        std::process::Command::new("chmod")
            .arg("+x")
            .arg(&p)
            .status()
            .unwrap();
    }
    let good = dir.join("good.json");
    std::fs::write(&good, r#"{"partition": "local"}"#).unwrap();
    let refuse = |config: &Path, path: &str, extra: &[&str]| -> String {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_subsoil"));
        cmd.arg("calibrate")
            .arg(dir.join("calibration.json"))
            .arg("--funnel")
            .arg(dir.join("funnel.json"))
            .arg("--cache")
            .arg(dir.join("cache"))
            .args(["--executor", "slurm", "--slurm-config"])
            .arg(config)
            .args(extra)
            .env("PATH", path);
        let out = cmd.output().unwrap();
        assert!(!out.status.success());
        let e = String::from_utf8_lossy(&out.stderr).into_owned();
        assert!(!e.contains("called"), "a Slurm command ran: {e}");
        e
    };
    let with_fakes = format!("{}:/usr/bin:/bin", bin.display());
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let e = refuse(&good, &empty.display().to_string(), &[]);
    assert!(e.contains("no `sbatch` on the PATH"), "{e}");
    let no_partition = dir.join("no-partition.json");
    std::fs::write(&no_partition, r#"{"time_limit_minutes": 5}"#).unwrap();
    let e = refuse(&no_partition, &with_fakes, &[]);
    assert!(
        e.contains("partition") && e.contains("no-partition.json"),
        "{e}"
    );
    let e = refuse(&good, &with_fakes, &["--no-cache"]);
    assert!(e.contains("--no-cache"), "{e}");
    // A search's passes come back through the result cache: refused without one.
    let out = Command::new(env!("CARGO_BIN_EXE_subsoil"))
        .arg("optimise")
        .arg(root().join("designs/search_short.json"))
        .args(["--executor", "slurm", "--slurm-config"])
        .arg(&good)
        .arg("--no-cache")
        .arg("--out")
        .arg(dir.join("opt"))
        .arg("--beds")
        .arg(dir.join("beds"))
        .env("PATH", &with_fakes)
        .current_dir(root())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("--no-cache") && !e.contains("called"), "{e}");
    assert!(
        !dir.join("beds").exists(),
        "nothing prepared before the refusal"
    );
    // A cache that cannot be made: a file stands where its folder would be.
    std::fs::write(dir.join("cache"), "not a folder").unwrap();
    let e = refuse(&good, &with_fakes, &[]);
    assert!(e.contains("run cache") && e.contains("cache"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs `cmd` (a `--json` command), through Slurm where `slurm` is given; its JSON document.
fn json_of(mut cmd: Command, slurm: Option<(&Cluster, &Path)>, what: &str) -> serde_json::Value {
    cmd.env("RAYON_NUM_THREADS", "2");
    if let Some((cluster, config)) = slurm {
        cmd.args(["--executor", "slurm", "--slurm-config"])
            .arg(config)
            .env("SLURM_CONF", &cluster.conf);
    }
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{what} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// CBSA scaled down to fit the tiny bin at 100 mm depth (as the design-search test's).
#[test]
fn a_comparison_and_a_search_through_slurm_give_the_local_results_bit_for_bit() {
    let Some(cluster) = Cluster::start("cluster-compare") else {
        return;
    };
    let dir = tmp("compare");
    let design = dir.join("small.json");
    std::fs::write(&design, small_cbsa("small CBSA", true).to_string()).unwrap();
    let config = dir.join("slurm.json");
    std::fs::write(&config, r#"{"partition": "local", "poll_interval_s": 0.3}"#).unwrap();
    let compare = |out: &str, slurm: bool| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_subsoil"));
        cmd.arg("compare")
            .args([
                "--preset",
                "tiny",
                "--seed",
                "7",
                "--speeds-kmh",
                "5,7",
                "--json",
            ])
            .arg("--bin")
            .arg(root().join("calibration/soil_bin.json"))
            .arg("--designs")
            .arg(&design)
            .arg("--beds")
            .arg(dir.join("beds"))
            .arg("--out")
            .arg(dir.join(out))
            // A cache of its own: the Slurm tasks must run the passes, not find the local ones.
            .arg("--cache")
            .arg(dir.join(out).join("cache"))
            .current_dir(root());
        let mut v = json_of(
            cmd,
            slurm.then_some((&cluster, config.as_path())),
            "compare",
        );
        // Wall times differ; everything else is the pass's result.
        for c in v["cases"].as_array_mut().unwrap() {
            c.as_object_mut().unwrap().remove("wall_s");
        }
        v["cases"].clone()
    };
    let local = compare("local", false);
    assert_eq!(local.as_array().unwrap().len(), 2);
    let slurm = compare("slurm", true);
    assert_eq!(slurm, local);
    // Both passes ran as tasks of one array.
    let jobs: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("slurm/slurm/jobs.json")).unwrap())
            .unwrap();
    assert_eq!(jobs["jobs"].as_array().unwrap().len(), 1, "{jobs}");
    assert_eq!(
        jobs["jobs"][0]["cases"].as_array().unwrap().len(),
        2,
        "{jobs}"
    );

    // A design search on the same bed: the initial design, the closing evaluations.
    std::fs::write(
        dir.join("search.json"),
        serde_json::json!({
            "name": "tiny-edge",
            "base_design": "small.json",
            "variables": [ { "name": "edge_scale", "bounds": [0.8, 1.2], "resolution": 0.005 } ],
            "speeds_kmh": [7.0],
            "preset": "tiny",
            "bin": root().join("calibration/soil_bin.json"),
            "bed_seed": 7,
            "budget": 5,
            "initial_design": { "type": "latin_hypercube", "runs": 5 },
            "batch_size": 2,
            "seed": 3,
            "centre_repeats": 1,
            "baselines": { "CBSA": "small.json" }
        })
        .to_string(),
    )
    .unwrap();
    let optimise = |out: &str, slurm: bool| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_subsoil"));
        cmd.arg("optimise")
            .arg(dir.join("search.json"))
            .arg("--json")
            .arg("--beds")
            .arg(dir.join("beds"))
            .arg("--out")
            .arg(dir.join(out))
            .arg("--cache")
            .arg(dir.join(out).join("cache"));
        let mut v = json_of(
            cmd,
            slurm.then_some((&cluster, config.as_path())),
            "optimise",
        );
        // What differs by where it ran: wall times, output paths, passes run by the driver.
        fn strip(v: &mut serde_json::Value) {
            match v {
                serde_json::Value::Object(m) => {
                    for k in ["wall_s", "new_evaluations", "best_design"] {
                        m.remove(k);
                    }
                    m.values_mut().for_each(strip);
                }
                serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
                _ => {}
            }
        }
        strip(&mut v);
        v
    };
    let local = optimise("search-local", false);
    let slurm = optimise("search-slurm", true);
    assert_eq!(slurm, local);
    let jobs: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("search-slurm/slurm/jobs.json")).unwrap(),
    )
    .unwrap();
    // The initial design as one array, the closing evaluations as another.
    assert!(jobs["jobs"].as_array().unwrap().len() >= 2, "{jobs}");
    let _ = std::fs::remove_dir_all(&dir);
}
