#!/usr/bin/env python3
"""Snakemake's cluster command for femo's Slurm profile: submits the job script given as the
last argument with sbatch, asking for the rule's threads, memory (mem_mb) and time (runtime,
minutes), and prints the Slurm job id. Slurm's log of the job goes to logs/slurm/ in the
sweep's folder (Snakemake's working directory). FEMO_SBATCH_ARGS adds sbatch options."""
import json
import os
import re
import shlex
import subprocess
import sys


def properties(jobscript):
    """The job's properties, as Snakemake writes them into its job script."""
    with open(jobscript) as f:
        for line in f:
            m = re.match(r"# properties = (.*)", line)
            if m:
                return json.loads(m.group(1))
    return {}


def main():
    jobscript = sys.argv[-1]
    p = properties(jobscript)
    rule = p.get("rule") or p.get("groupid") or "job"
    resources = p.get("resources", {})
    os.makedirs(os.path.join("logs", "slurm"), exist_ok=True)
    cmd = ["sbatch", "--parsable", "--job-name", "femo-" + rule,
           "--cpus-per-task", str(p.get("threads", 1)),
           "--output", os.path.join("logs", "slurm", rule + "-%j.log")]
    if "mem_mb" in resources:
        cmd += ["--mem", str(resources["mem_mb"])]
    if "runtime" in resources:
        cmd += ["--time", str(resources["runtime"])]
    cmd += shlex.split(os.environ.get("FEMO_SBATCH_ARGS", ""))
    cmd.append(jobscript)
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.stderr.write("femo profile: sbatch failed: " + r.stderr.strip() + "\n")
        return 1
    print(r.stdout.strip().split(";")[0])
    return 0


if __name__ == "__main__":
    sys.exit(main())
