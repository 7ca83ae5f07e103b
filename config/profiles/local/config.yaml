# Snakemake 9 profile: the default run on one machine (2 cores), the same as `snakemake --cores 2`.
#   snakemake --profile config/profiles/local
# Every rule declares threads and resources (mem_mb, runtime) in the Snakefile; locally only
# `cores` limits how many jobs run at once.
executor: local
cores: 2
