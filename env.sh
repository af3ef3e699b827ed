# Source me (bash/zsh):  . ./env.sh
# Activates the project venv and makes its prefix an ament prefix, so that on a machine with ros2cli
# `ros2 run kiro_hydraulic kiro_plant` finds <venv>/lib/kiro_hydraulic/kiro_plant (pip installs the
# package marker share/ament_index/resource_index/packages/kiro_hydraulic and share/kiro_hydraulic/package.xml
# there; see docs/architecture.md). Also pins BLAS to one thread: extra threads fight the 1 kHz loops.
_kiro_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
if [ ! -x "$_kiro_root/.venv/bin/python" ]; then
    echo "env.sh: $_kiro_root/.venv missing: run 'make venv' first" >&2
    return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
. "$_kiro_root/.venv/bin/activate"
_kiro_prefix="$_kiro_root/.venv"
case ":${AMENT_PREFIX_PATH:-}:" in
    *":$_kiro_prefix:"*) ;;
    *) export AMENT_PREFIX_PATH="$_kiro_prefix${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
unset _kiro_root _kiro_prefix
