#!/bin/bash
# Render an animation on a Slurm cluster: one array task per contiguous
# block of frames (`--shard auto` reads SLURM_ARRAY_TASK_ID −
# SLURM_ARRAY_TASK_MIN and SLURM_ARRAY_TASK_COUNT), every task sharing one
# node cache on a shared file system. The union of the tasks' frames is,
# byte for byte, what one `avis render` of the whole sequence writes.
#
#   sbatch --array=0-7 deploy/slurm.sbatch            # 8 blocks
#   SCENE=shots/walk.toml OUT=frames/walk.exr sbatch --array=0-15 deploy/slurm.sbatch
#
# A task that fails can be resubmitted alone (sbatch --array=5 ...): the
# cache gives it back what it had finished.
#SBATCH --job-name=avis-render
#SBATCH --array=0-7
#SBATCH --cpus-per-task=8
#SBATCH --mem=8G
#SBATCH --time=04:00:00
#SBATCH --output=avis-render-%A_%a.log
set -euo pipefail

AVIS=${AVIS:-avis}
SCENE=${SCENE:-fixtures/scenes/fox_walk.toml}
OUT=${OUT:-frames/fox_walk.exr}
CACHE=${CACHE:-$PWD/avis-cache}
# Extra flags for every task, e.g. FLAGS="--frames 0..240 --quality high".
read -r -a FLAGS <<< "${FLAGS:-}"

exec "$AVIS" render "$SCENE" --shard auto --cache "$CACHE" -o "$OUT" "${FLAGS[@]}"
