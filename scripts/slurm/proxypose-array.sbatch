#!/bin/bash
# ProxyPose on a Slurm cluster: one array task per shard of a jobs file.
#
#   sbatch scripts/slurm/proxypose-array.sbatch JOBS.jsonl OUT_DIR [batch options]
#
# Each task runs `proxypose batch JOBS.jsonl --out OUT_DIR`, which takes its
# shard from the array variables ((SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN)
# of SLURM_ARRAY_TASK_COUNT), so any --array size works without editing the
# command: `sbatch --array=0-31 ...` spreads the jobs over 32 GPUs. The model
# is loaded once per task and reused for all of its jobs. Resubmitting the
# same line after a pre-emption, a time-out or a failure redoes only the jobs
# whose folder OUT_DIR/ID/ is missing (jobs that failed are skipped unless
# `--retry-failed` is given after OUT_DIR). `proxypose batch --status OUT_DIR`
# prints where the batch stands. docs/batch.md has the details.
#
# Set before submitting (sbatch passes the environment on):
#   ORT_DYLIB_PATH   onnxruntime-gpu's libonnxruntime.so.1.31.1, e.g.
#                    $VENV/lib/python3.11/site-packages/onnxruntime/capi/libonnxruntime.so.1.31.1
#   PROXYPOSE        the proxypose binary (default: `proxypose` on PATH)
#   PROXYPOSE_DEVICE cuda (default) or cpu: the device of jobs that name none
#
# The GPU: `--gres=gpu:1` gives each task one GPU, and Slurm sets
# CUDA_VISIBLE_DEVICES to it, so it is CUDA device 0 inside the task, the
# one ONNX Runtime's CUDA provider uses. Do not set CUDA_VISIBLE_DEVICES
# yourself. The 14B model needs about 60 GB of GPU memory (an H100 80GB).
#
#SBATCH --job-name=proxypose
#SBATCH --array=0-7
#SBATCH --gres=gpu:1
#SBATCH --cpus-per-task=8
#SBATCH --mem=64G
#SBATCH --time=12:00:00
#SBATCH --output=proxypose-%A_%a.out
# A pre-empted task goes back to the queue; its jobs resume from what is done.
#SBATCH --requeue
set -euo pipefail

if [ $# -lt 2 ]; then
  echo "usage: sbatch $0 JOBS.jsonl OUT_DIR [proxypose batch options]" >&2
  exit 2
fi
jobs=$1 out=$2
shift 2
: "${ORT_DYLIB_PATH:?set ORT_DYLIB_PATH to the onnxruntime-gpu library libonnxruntime.so.1.31.1}"
export ORT_DYLIB_PATH
echo "proxypose-array: task ${SLURM_ARRAY_TASK_ID:-?} of array ${SLURM_ARRAY_JOB_ID:-?} on $(hostname)," \
     "CUDA_VISIBLE_DEVICES=${CUDA_VISIBLE_DEVICES:-unset}"
exec "${PROXYPOSE:-proxypose}" batch "$jobs" --out "$out" --device "${PROXYPOSE_DEVICE:-cuda}" "$@"
