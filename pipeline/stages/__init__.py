"""Stages of the workflow: each reads canonical tables (or raw logs), calls the numeric core and
writes canonical tables. One function per stage; the CLI and the Snakefile call these."""
