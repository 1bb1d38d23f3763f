#!/usr/bin/env python3
"""Snakemake's cluster status command for femo's Slurm profile: prints running, success or
failed for the Slurm job id given, from `scontrol show job` while slurmctld knows the job, else
from sacct (Slurm's accounting)."""
import subprocess
import sys

RUNNING = {"PENDING", "CONFIGURING", "RUNNING", "COMPLETING", "SUSPENDED", "RESIZING",
           "REQUEUED", "REQUEUE_FED", "REQUEUE_HOLD", "SIGNALING", "STAGE_OUT", "STOPPED"}


def state_of(jobid):
    """The job's state, or None when neither slurmctld nor sacct knows it."""
    r = subprocess.run(["scontrol", "show", "job", "-o", jobid], capture_output=True,
                       text=True, timeout=30)
    if r.returncode == 0:
        for field in r.stdout.split():
            if field.startswith("JobState="):
                return field.split("=", 1)[1]
    elif "Invalid job id" not in r.stderr:
        return "PENDING"  # slurmctld busy or restarting: ask again at the next check
    r = subprocess.run(["sacct", "-j", jobid, "-X", "-n", "-P", "-o", "State"],
                       capture_output=True, text=True, timeout=30)
    lines = [l.strip() for l in r.stdout.splitlines() if l.strip()]
    return lines[0].split()[0] if r.returncode == 0 and lines else None


def main():
    try:
        state = state_of(sys.argv[1])
    except subprocess.TimeoutExpired:
        state = "PENDING"
    if state in RUNNING:
        print("running")
    elif state == "COMPLETED":
        print("success")
    else:
        print("failed")  # FAILED, CANCELLED, TIMEOUT, OUT_OF_MEMORY, NODE_FAIL, or unknown
    return 0


if __name__ == "__main__":
    sys.exit(main())
