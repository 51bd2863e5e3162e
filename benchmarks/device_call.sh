# The second of the two device calls (benchmarks/NOTES.md, "Next device call"): the
# window study at N = 1e6 over the candidate layouts, then benchmarks.throughput with the
# fastest of them, in one call. Run from the repository root on the device machine after
# `bash .wp/a/install.sh` (carry .wp/a), with carry .wp/b .wpcarry .whl, e.g.
#   CALL_LIMIT=580 bash benchmarks/device_call.sh
# CALL_LIMIT: the call's timeout_s (the throughput run gets what the window study left,
# less 45 s); WIN_LIMIT: the window study's share (it saves after each variant);
# VARIANTS: the window's layouts (the first is the baseline the pick must beat by 2 %).
bash .wp/b/install.sh || exit $?
pip install -q --no-index --no-deps --target /tmp/site .whl/*.whl || exit $?
export PYTHONPATH=/tmp/site:$PWD WARP_SCSG_KERNEL_CACHE=$PWD/.wpcarry PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,driver_version,clocks.max.sm,power.limit --format=csv
# default: the throughput preset against session 14's untimed candidates on it (the
# default kernel and the fc forms were timed in session 14: benchmarks/NOTES.md)
VARIANTS=${VARIANTS:-"4::stats+np+xc+xs 4::stats+np+xc+xs+ss 4::stats+np+evel+xc+xs 4::stats+np+xc+xs@assignrot"}
# shellcheck disable=SC2086
timeout "${WIN_LIMIT:-190}" python -m benchmarks.window --out "$OUT" --variants $VARIANTS \
  --sizes 1e6 --steps 5090 --windows stats_from_0
echo "window study done at ${SECONDS} s"
# the fastest agreeing layout without an '@' edit, its fast-compile twin if within 3 %,
# the first variant's layout unless it beats that by more than 2 %
L=$(python -m benchmarks.window --pick "$OUT") || L=""
TP_BUDGET=$((${CALL_LIMIT:-590} - SECONDS - 45))
if [ "$TP_BUDGET" -ge 380 ]; then
  SZ="--jax-sizes 1e2,1e4,1e5,1e6 --jax-sparse-sizes 1e5"
else # a short call: the curve's top, JAX where it counts, no ncu
  SZ="--sizes 1e3,1e4,1e5,3e5,1e6 --jax-sizes 1e4,1e6 --no-ncu"
fi
echo "layout [$L], throughput budget ${TP_BUDGET} s: $SZ"
[ "$TP_BUDGET" -ge 120 ] || exit 0
# shellcheck disable=SC2086
python -m benchmarks.throughput --gpu --out "$OUT" --target-seconds 0.4 --budget "$TP_BUDGET" \
  $SZ ${L:+--layout "$L"}
