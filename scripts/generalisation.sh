#!/usr/bin/env bash
# The quick recipe on scenes it was not tuned on: renders a fixed held-out set, trains
# `train --scene S --quick` on each and prints one table of the test medians against the
# no-image floors (T = 0, identity rotation), with each run's length and time.
#
#   scripts/generalisation.sh [--only NAME,...] [--out DIR] [--seed N] [--render-only]
#
# The set was fixed before any of it was trained on (2026-12-24); the recipe was tuned on
# the built-in street and on ShopFacade's trajectories only, neither of which is here:
#   street-seed7  the built-in family's street with another seed (4k training pairs)
#   street-long   longer, faster walks with more sideways spread, 40 training walks
#   shop-x2       ShopFacade's trajectories with every distance doubled (15 m baselines)
#   shop-large    ShopFacade's trajectories at 1.4x, six copies 70 m apart along a street:
#                 about 8,000 training pairs with baselines of about 10 m, the size of
#                 the larger Cambridge scene the recipe once failed on
# Test frames are rendered at the training frames' size (the recipe is what is checked,
# not the keypoint baseline). Runs go to DIR/runs/NAME; scenes are rendered once.
set -euo pipefail
cd "$(dirname "$0")/.."

out=heldout
only=""
seed=1
render_only=0
while [ $# -gt 0 ]; do
    case "$1" in
        --out) out="$2"; shift 2 ;;
        --only) only="$2"; shift 2 ;;
        --seed) seed="$2"; shift 2 ;;
        --render-only) render_only=1; shift ;;
        -h|--help) sed -n 2,20p "$0"; exit 0 ;;
        *) echo "generalisation.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
    esac
done
bin="${RPNET_BIN:-target/release/rpnet-gpu}"
[ -x "$bin" ] || cargo build --release
shop=data/cambridge/ShopFacade
[ -f "$shop/dataset_train.txt" ] || shop=../shared/data/cambridge/ShopFacade
mkdir -p "$out/poses" "$out/scenes" "$out/runs"

# A Cambridge pose file with its camera centres scaled by $2 and shifted by $3 metres
# along x, its frames' paths prefixed with $4 (seq2/... becomes c1seq2/...: each copy
# its own walks); rotations unchanged.
transform_poses() {
    awk -v s="$2" -v dx="$3" -v prefix="$4" 'NR > 3 && NF == 8 {
        printf "%s%s %.6f %.6f %.6f %s %s %s %s\n", prefix, $1, $2 * s + dx, $3 * s, $4 * s, $5, $6, $7, $8 }' "$1"
}

make_pose_scene() { # name scale copies
    local dir="$out/poses/$1"
    [ -f "$dir/dataset_test.txt" ] && return
    mkdir -p "$dir"
    for f in dataset_train.txt dataset_test.txt; do
        head -n 3 "$shop/$f" > "$dir/$f"
        for ((k = 0; k < $3; k++)); do
            # Copy k's sequences are named c<k>seq<n>: each copy is its own walks.
            transform_poses "$shop/$f" "$2" "$((k * 70))" "c${k}" >> "$dir/$f"
        done
    done
}

render() { # name synth-options...
    local name="$1"; shift
    local scene="$out/scenes/$name"
    if [ -f "$scene/pair_kinds.txt" ]; then return; fi
    echo "== rendering $name: synth $*" >&2
    "$bin" synth --out "$scene" --test-size same "$@" >&2
}

wanted() { [ -z "$only" ] || [[ ",$only," == *",$1,"* ]]; }

names=(shop-large shop-x2 street-long street-seed7)
for name in "${names[@]}"; do
    wanted "$name" || continue
    case "$name" in
        street-seed7) render "$name" --builtin --seed 7 ;;
        street-long) render "$name" --builtin --seed 11 --frames 45 --step 0.9 --lateral 2 --train-seqs 40 ;;
        shop-x2) make_pose_scene "$name" 2 1; render "$name" --poses "$out/poses/$name" ;;
        shop-large) make_pose_scene "$name" 1.4 6; render "$name" --poses "$out/poses/$name" ;;
    esac
    run="$out/runs/$name-seed$seed"
    if [ "$render_only" = 0 ] && [ ! -f "$run/test_results.json" ]; then
        echo "== training on $name (seed $seed)" >&2
        start=$(date +%s)
        if [ -f "$run/config.json" ]; then
            "$bin" train --resume "$run"
        else
            "$bin" train --scene "$out/scenes/$name" --quick --seed "$seed" --run "$run"
        fi
        echo $(( $(date +%s) - start )) > "$run/wall_seconds.txt"
    fi
done

# The table: one line a scene, from each run's config.json and test_results.json.
python3 - "$out/runs" "$seed" "${names[@]}" <<'EOF'
import json, os, sys
runs, seed, names = sys.argv[1], sys.argv[2], sys.argv[3:]
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "unknown CPU")
print(f"held-out scenes, the quick recipe, seed {seed} ({cpu}, {os.cpu_count()} cores)\n")
print("| scene | train pairs | steps | passes | RPNet T (m) | R (deg) | floor T (m) | R (deg) | T, R / floors | kept | wall |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for name in names:
    run = os.path.join(runs, f"{name}-seed{seed}")
    try:
        cfg = json.load(open(os.path.join(run, "config.json")))
        res = json.load(open(os.path.join(run, "test_results.json")))
    except OSError:
        continue
    s, f = res["summary"], res["floor"]
    t, r = s["median_translation_m"], s["median_rotation_deg"]
    ft, fr = f["median_translation_m"], f["median_rotation_deg"]
    length = cfg.get("length") or {}
    pairs = length.get("train_pairs", 0)
    passes = cfg["steps"] * cfg["batch"] / pairs if pairs else float("nan")
    kept = next((l.split("kept for the test: ", 1)[1].split(",")[0] for l in open(os.path.join(run, "train.log")) if "kept for the test" in l), "?")
    wall = open(os.path.join(run, "wall_seconds.txt")).read().strip() if os.path.exists(os.path.join(run, "wall_seconds.txt")) else "?"
    wall = f"{int(wall) // 60}m{int(wall) % 60:02d}s" if wall.isdigit() else wall
    print(f"| {name} | {pairs} | {cfg['steps']} | {passes:.1f} | {t:.2f} | {r:.2f} | {ft:.2f} | {fr:.2f} | {t / ft:.2f}, {r / fr:.2f} | {kept} | {wall} |")
EOF
