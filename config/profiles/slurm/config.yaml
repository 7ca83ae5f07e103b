# Snakemake 9 profile: submit every job to SLURM with snakemake-executor-plugin-slurm
# (pip install -e '.[slurm]').
#   snakemake --profile config/profiles/slurm
# Run it on a login node (or any host with sbatch/squeue) whose file system the compute nodes
# share, from the environment where `motonav` is installed: sbatch --export=ALL hands that
# environment (PATH, virtualenv) to every job.
#
# Per job the plugin calls `sbatch -t <runtime> --mem <mem_mb> --cpus-per-task <threads>
# --ntasks 1 [-p <partition>] [-A <account>]`, with runtime, mem_mb and threads from each rule in
# the Snakefile; one job per rule and run, one vectorised sweep job per run, one report job.
executor: slurm
jobs: 50 # SLURM jobs queued or running at once
latency-wait: 60 # seconds to wait for outputs to show up on the shared file system

# Partition and account: placeholders. Without them the plugin takes the cluster's default
# partition (the one `sinfo` marks with *) and tries to guess an account from sacct, else submits
# without one; that is what the one-node test cluster (.ci/install-slurm.sh) needs. On a real
# cluster, uncomment and fill in, or give them on the command line:
#   snakemake --profile config/profiles/slurm \
#     --default-resources slurm_partition=<partition> slurm_account=<account>
# default-resources:
#   slurm_partition: "<partition>"
#   slurm_account: "<account>"

# Job status: 'squeue', for clusters without an accounting database (no slurmdbd, sacct does not
# work). squeue forgets a job MinJobAge seconds after it ends (slurm.conf, default 300 s), and the
# plugin only honours 'squeue' when MinJobAge >= 3 x slurm-init-seconds-before-status-checks;
# below that it switches back to sacct if the sacct binary exists. On a cluster with slurmdbd,
# delete this line: the plugin then uses sacct.
slurm-status-command: squeue
# Seconds before the first status check, and the base interval between checks (the plugin's
# default is 40). The jobs of this workflow take seconds, so every DAG level waits about this long.
slurm-init-seconds-before-status-checks: 20
