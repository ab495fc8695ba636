#!/bin/bash
# Pull workers of campaign 'paper', written by `campaign slurm` (granular-campaign 0.1.0).
# Each array task is one worker: it claims runs from the shared database
# until none is left or the next would not end before the time limit;
# on Slurm's warning (USR1) it checkpoints its run and hands it back.
#SBATCH --job-name=campaign-paper
#SBATCH --array=0-63
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=2
#SBATCH --time=12:00:00
#SBATCH --signal=B:USR1@300
#SBATCH --output=/scratch/sweep/runs/slurm/%x-%A_%a.out
#SBATCH --partition=compute
#SBATCH --account=granular
#SBATCH --qos=long
#SBATCH --mem=8G
set -euo pipefail
# No run is claimed that would not end 300 s before the limit.
deadline=$(( $(date +%s) + 43200 - 300 ))
export CAMPAIGN_DB='postgres://sweep@db.cluster:5432/campaigns'
exec '/home/me/bin/campaign' worker --campaign 'paper' --exit-when-empty --jobs 1 \
  --threads-per-run 2 --runs-dir '/scratch/sweep/runs' --deadline "$deadline"
