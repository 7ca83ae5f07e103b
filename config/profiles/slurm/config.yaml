# Snakemake 9 profile: submit every job to SLURM with snakemake-executor-plugin-slurm
# (pip install -e '.[slurm]').
#   snakemake --profile config/profiles/slurm
# Run it on a login node (or any host with sbatch/squeue) whose file system the compute nodes
# share, from the environment where `motonav` is installed: sbatch --export=ALL hands that
# environment (PATH, virtualenv) to every job.
#
# Per job the plugin calls `sbatch -t <runtime> --mem <mem_mb> --cpus-per-task <threads>
# --ntasks 1 [-p <partition>] [-A <account>]`, with runtime, mem_mb and threads from each rule in
# the Snakefile. The per-run rules form one group job per run (below): one submission runs a run's
# chain from simulate/ingest to its reports in series, so a campaign of N runs is about N + 7
# SLURM jobs, not 11 N + 7, and the per-job start-up (queueing, a Python and Snakemake start,
# status polling) is paid once per run. Its mem_mb is the largest of the chain's rules, its
# runtime their sum (Snakemake's group resources). Results are the same bytes: the same commands
# run (tests/test_slurm.py compares a grouped SLURM run with a local one).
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

# One group job per run (group "run", one connected component each): the campaign-level rules
# (sweep_campaign, lambda_table, the montage and the campaign report) stay single jobs, and so
# do the λ study's case jobs (rule lambda_study_case, 1500 MB): each already runs
# lambda_study.cases_per_job cases (5 by default, about 15 s), so the cluster runs the default
# campaign's six side by side, each paying the queue and a Snakemake start once for five cases.
groups:
  simulate: run
  simulate_crossbow: run
  ingest: run
  condition: run
  navigate: run
  # Issue #27. calibrate with split other_runs reads the vehicle's other runs, which joins their
  # chains into one group job (one connected component): still one submission per vehicle.
  calibrate: run
  outages: run
  score: run
  export_gis: run
  export_foxglove: run
  sweep_run: run
  report_run: run
  report_signals: run
  report_algorithms: run
group-components:
  run: 1
# A group job's layers that could run side by side are stacked in series within one core
# (Snakemake's group resources honour --cores): each group asks SLURM for 1 CPU and the largest
# mem_mb of its rules, not the sum of five parallel reports.
cores: 1
