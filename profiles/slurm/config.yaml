# femo's Snakemake profile for a Slurm cluster (Snakemake 7, Debian 12's 7.21):
#
#   femo sweep SPEC.json --out DIR
#   snakemake --profile FEMO/profiles/slurm -s DIR/Snakefile -d DIR
#
# Each rule becomes one sbatch job with the rule's threads (--cpus-per-task), memory (--mem,
# the rule's mem_mb) and time (--time, its runtime in minutes), which femo sweep estimates from
# femo's measured figures; Slurm's own log of each job goes to DIR/logs/slurm/<rule>-<jobid>.log,
# femo's to DIR/logs/. FEMO_SBATCH_ARGS adds sbatch options (a partition, an account).
# Snakemake checks its jobs every 10 s (every second with CI=true in its environment).
cluster: "submit.py"
cluster-status: "status.py"
cluster-cancel: "scancel"
jobs: 100
# A failed job (killed, out of time, a node lost) is submitted again twice.
restart-times: 2
# A killed Snakemake leaves its running jobs' outputs marked incomplete: run them again.
rerun-incomplete: true
# The other models go on when one fails.
keep-going: true
latency-wait: 60
max-status-checks-per-second: 10
# The summary and the final target run where Snakemake runs (the Snakefile's localrules).
local-cores: 1
