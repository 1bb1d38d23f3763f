#!/usr/bin/env python3
"""The figures of bench/sweep.sh from its WORK folder: python3 bench/sweep_figures.py WORK
LOCAL_S RERUN_S SLURM_S|null (the wall times sweep.sh measured). Prints one JSON line."""
import csv, glob, json, os, re, sys
work, local_s, rerun_s = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
slurm_s = None if sys.argv[4] == "null" else float(sys.argv[4])

def runs(d):
    """Steps run, per femo run log line ("N steps (k run, ...)"), and the store's entries."""
    ran = 0
    for log in glob.glob(os.path.join(d, "logs", "*", "*.log")):
        for line in open(log):
            m = re.match(r"femo run: .*, (\d+) steps \((\d+) run, ", line)
            if m:
                ran += int(m.group(2))
    store = [e for e in os.listdir(os.path.join(d, "store")) if not e.startswith(".")]
    return ran, len(store)

def busy(d):
    """The seconds the jobs' commands ran (Snakemake's benchmark s, femo run's wall clock)."""
    total = 0.0
    for f in glob.glob(os.path.join(d, "benchmarks", "*", "*.tsv")):
        total += float(next(csv.DictReader(open(f), delimiter="\t"))["s"])
    return total

def memory(d):
    """Each job's peak (Snakemake's benchmark max_rss, MB) against its request."""
    m = json.load(open(os.path.join(d, "sweep.json")))
    jobs = [("models/" + x["name"], x["resources"]) for x in m["models"]]
    jobs += [("shared/" + x["name"], x["resources"]) for x in m["shared"]]
    worst, over = 0.0, []
    for name, res in jobs:
        if not os.path.exists(os.path.join(d, "benchmarks", name + ".tsv")):
            continue  # the job failed
        row = next(csv.DictReader(open(os.path.join(d, "benchmarks", name + ".tsv")), delimiter="\t"))
        rss = float(row["max_rss"])
        worst = max(worst, rss / res["mem_mb"])
        if rss > res["mem_mb"]:
            over.append(name)
    return len(jobs), worst, over

def same_bytes(a, b):
    """Every file of the models and shared steps but the reports and records (times) and the
    rasterization's sidecar (it names its input's absolute path)."""
    diff, n = [], 0
    for f in sorted(glob.glob(os.path.join(a, "models", "**", "*"), recursive=True)):
        if not os.path.isfile(f) or os.path.basename(f) in ("report.json", "report.html", "step.json", "labels.json"):
            continue
        g = os.path.join(b, os.path.relpath(f, a))
        n += 1
        if not os.path.exists(g) or open(f, "rb").read() != open(g, "rb").read():
            diff.append(os.path.relpath(f, a))
    return n, diff

local = os.path.join(work, "local")
ran, unique = runs(local)
jobs, worst, over = memory(local)
names = [m["name"] for m in json.load(open(os.path.join(local, "sweep.json")))["models"]]
failed = [n for n in names if not os.path.exists(os.path.join(local, "models", n, "report.json"))]
out = {"models": len(names), "failed_models": failed,
       "jobs": jobs, "local_s": local_s, "rerun_s": rerun_s,
       "steps_run": ran, "unique_steps": unique, "every_shared_step_once": ran == unique,
       "local_peak_over_request_max": round(worst, 3), "local_jobs_over_request": over}
if slurm_s is not None:
    sl = os.path.join(work, "slurm")
    n, diff = same_bytes(local, sl)
    ran_s, unique_s = runs(sl)
    jobs_s, worst_s, over_s = memory(sl)
    # The time outside the jobs' commands, per job: Snakemake's scheduling, and on Slurm the
    # submission, the queue, the job's own Snakemake and the status checks. Jobs run one at a
    # time either way (2 threads each on 2 cores), so the difference is the Slurm path's
    # overhead, whatever the commands' own times were (they vary with the machine's load).
    outside_local = (local_s - busy(local)) / jobs
    outside_slurm = (slurm_s - busy(sl)) / jobs
    out.update({"slurm_s": slurm_s, "slurm_wall_difference_per_job_s": round((slurm_s - local_s) / jobs, 2),
                "local_outside_commands_per_job_s": round(outside_local, 2),
                "slurm_outside_commands_per_job_s": round(outside_slurm, 2),
                "slurm_overhead_per_job_s": round(outside_slurm - outside_local, 2),
                "slurm_every_shared_step_once": ran_s == unique_s,
                "same_bytes_files": n, "differing_files": diff,
                "slurm_peak_over_request_max": round(worst_s, 3), "slurm_jobs_over_request": over_s,
                "sacct_jobs": sum(1 for _ in open(os.path.join(work, "sacct.txt")))})
print(json.dumps(out))
