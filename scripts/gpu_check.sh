#!/usr/bin/env bash
# One prepared measurement of a GPU machine: the engine against the CPU reference, the kernel
# benchmark at GPU sizes, the training step at 224 with 4, 16 and 64 pairs, and the same
# network in PyTorch on CUDA where it is installed, as one table with the ratios.
#
#   scripts/gpu_check.sh --pack DIR   on the build machine: builds the release binary and the
#                                     benchmark executables and puts them, this script and
#                                     scripts/torch_rpnet.py into DIR (no Rust needed later)
#   DIR/gpu_check.sh [--pairs 4,16,64] [--quick]
#                                     on the GPU machine; writes DIR/gpu_check-<host>.txt
#
# --quick: the smallest sizes only (a smoke run, e.g. on lavapipe with RPNET_KERNELS=tiled).
# Each step has its own time limit, and the whole run stays under 8 minutes.
set -u
here="$(cd "$(dirname "$0")" && pwd)"

if [ "${1:-}" = "--pack" ]; then
    out="${2:?usage: gpu_check.sh --pack DIR}"
    root="$(cd "$here/.." && pwd)"
    mkdir -p "$out"
    (cd "$root" && cargo build --release) || exit 1
    # The bench executables' paths, from cargo's own report.
    benches=$(cd "$root" && cargo bench --no-run --bench kernels --bench train_step --message-format=json 2>/dev/null |
        python3 -c 'import json,sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and "bench" in m["target"]["kind"]:
        print(m["target"]["name"], m["executable"])')
    [ -n "$benches" ] || { echo "cargo bench --no-run gave no executables" >&2; exit 1; }
    cp "$root/target/release/rpnet-gpu" "$out/"
    while read -r name exe; do cp "$exe" "$out/bench_$name"; done <<< "$benches"
    cp "$root/scripts/gpu_check.sh" "$root/scripts/torch_rpnet.py" "$out/"
    # Without their line tables the three binaries are about 21 MB instead of 160 (small
    # enough to travel with a working tree to a lent machine).
    if command -v strip > /dev/null; then
        strip "$out/rpnet-gpu" "$out"/bench_*
    else
        echo "no strip: the binaries keep their line tables (about 160 MB)" >&2
    fi
    echo "packed into $out: $(ls "$out" | tr '\n' ' ')"
    exit 0
fi

pairs_list="4,16,64"
quick=0
steps=""
while [ $# -gt 0 ]; do
    case "$1" in
        --pairs) pairs_list="$2"; shift 2 ;;
        --quick) quick=1; pairs_list="4"; steps="steps=1"; shift ;;
        *) echo "unknown option $1 (--pairs LIST, --quick, --pack DIR)" >&2; exit 2 ;;
    esac
done

bin="$here/rpnet-gpu"
[ -x "$bin" ] || bin="$here/../target/release/rpnet-gpu"
kbench="$here/bench_kernels"
tbench="$here/bench_train_step"
for f in "$bin" "$kbench" "$tbench"; do
    [ -x "$f" ] || { echo "missing $f: run scripts/gpu_check.sh --pack DIR on the build machine first" >&2; exit 1; }
done

# Vulkan needs the loader beside the driver: say what is missing now, not after a panic.
if ! ldconfig -p 2>/dev/null | grep -q 'libvulkan.so.1'; then
    echo "no Vulkan loader (libvulkan.so.1): install it (Debian/Ubuntu: apt-get install -y libvulkan1)" >&2
    exit 1
fi
if command -v nvidia-smi > /dev/null && ! ls /usr/share/vulkan/icd.d/nvidia_icd.json /etc/vulkan/icd.d/nvidia_icd.json > /dev/null 2>&1; then
    echo "warning: an NVIDIA GPU but no nvidia_icd.json: the driver's Vulkan part may be missing" >&2
fi

report="$here/gpu_check-$(hostname).txt"
log="$here/gpu_check-$(hostname).log"
: > "$log"
started=$(date +%s)
step() { # step SECONDS TITLE COMMAND...: runs with a limit, output to the log and kept for parsing
    local limit="$1" title="$2"; shift 2
    echo "== $title" | tee -a "$log" >&2
    timeout "$limit" "$@" 2>&1 | tee -a "$log"
    local rc=${PIPESTATUS[0]}
    [ "$rc" = 0 ] || echo "!! $title: exit $rc$( [ "$rc" = 124 ] && echo ' (time limit)')" | tee -a "$log" >&2
}

step 20 devices "$bin" devices > /dev/null
step 90 "check (every kernel family against the CPU reference)" "$bin" check > /dev/null
if [ $quick = 1 ]; then
    kernels=$(step 180 "kernel bench" "$kbench" --bench gemm)
else
    kernels=$(step 180 "kernel bench at GPU sizes" "$kbench" --bench --gpu-sizes)
fi
train=$(step 240 "train step, full network at 224, pairs $pairs_list" "$tbench" --bench "full-pairs=$pairs_list" $steps)

torch=""
py=$(command -v python3 || true)
if [ -n "$py" ] && "$py" -c 'import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)' 2>/dev/null; then
    for p in ${pairs_list//,/ }; do
        torch+=$(step 90 "PyTorch CUDA fp32, $p pairs" "$py" "$here/torch_rpnet.py" 224 "$p" 8 --device cuda)$'\n'
    done
else
    echo "no Python with torch and CUDA: PyTorch's column stays empty" | tee -a "$log" >&2
fi

{
    echo "# gpu_check on $(hostname), $(date -u +%Y-%m-%dT%H:%MZ), $(( $(date +%s) - started )) s"
    grep -m1 '^# adapter' <<< "$train"
    command -v nvidia-smi > /dev/null && nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | sed 's/^/# nvidia-smi: /'
    echo
    echo "| figure | rpnet-gpu | PyTorch CUDA | ratio |"
    echo "|---|---|---|---|"
    grep '^kernel=gemm' <<< "$kernels" | sed -E 's/.*shape=([^ ]+).*ms=([^ ]+) gflops=([^ ]+).*/| GEMM \1 | \3 GFLOP\/s (\2 ms) | | |/'
    for p in ${pairs_list//,/ }; do
        ours=$(grep -E "^model=full size=224 pairs=$p " <<< "$train" | sed -E 's/.*train_pairs_s=([^ ]+) infer_pairs_s=([^ ]+) peak_mib=([^ ]+).*/\1 \2 \3/')
        theirs=$(grep -E "B=$p " <<< "$torch" | sed -E 's/.*= ([0-9.]+) pairs\/s; inference ([0-9.]+) pairs\/s.*/\1 \2/')
        read -r ot oi om <<< "${ours:-- - -}"
        read -r tt ti <<< "${theirs:-- -}"
        ratio() { awk -v a="$1" -v b="$2" 'BEGIN { if (a + 0 > 0 && b + 0 > 0) printf "%.2fx", a / b; }'; }
        echo "| train step, $p pairs (pairs/s) | $ot (peak $om MiB) | $tt | $(ratio "$ot" "$tt") |"
        echo "| inference, $p pairs (pairs/s) | $oi | $ti | $(ratio "$oi" "$ti") |"
    done
    echo
    echo "kernels:"
    grep '^kernel=' <<< "$kernels"
} | tee "$report"
echo "table: $report; full output: $log" >&2
