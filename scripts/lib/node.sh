# Sourced by the start_*.sh scripts of single nodes: the common options, then the node itself.
#   node_args "$@"      fills NODE_ARGS from -p NAME:=VALUE (repeatable) and -h/--help (prints
#                       the script's header comment, lines 2 to NODE_HELP_LINES); any other
#                       option goes to the script's node_option function, if it defines one:
#                       node_option "$@" appends to NODE_ARGS and sets NODE_SHIFT to the number
#                       of words it took (0 or unset: not its option)
#   node_exec PKG EXE CONFIG   exec ros2_ws/install/PKG/lib/PKG/EXE with the package's
#                       share/PKG/config/CONFIG and NODE_ARGS
# A wrong option exits 2 with the script's name and a pointer to --help.
_NODE_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"

node_args() {
  NODE_ARGS=()
  local me; me="$(basename "$0")"
  while [ $# -gt 0 ]; do
    case "$1" in
      -p) [ $# -ge 2 ] || { echo "$me: -p needs NAME:=VALUE (see --help)" >&2; exit 2; }
          NODE_ARGS+=(-p "$2"); shift 2 ;;
      -h|--help) sed -n "2,${NODE_HELP_LINES:-5}p" "$0"; exit 0 ;;
      *)
        NODE_SHIFT=0
        if declare -F node_option >/dev/null; then node_option "$@"; fi
        if [ "${NODE_SHIFT:-0}" -gt 0 ]; then shift "$NODE_SHIFT"; continue; fi
        echo "$me: unknown option '$1' (see --help)" >&2; exit 2 ;;
    esac
  done
}

node_exec() {
  local pkg="$_NODE_ROOT/ros2_ws/install/$1"
  exec "$pkg/lib/$1/$2" --ros-args --params-file "$pkg/share/$1/config/$3" \
    ${NODE_ARGS[@]+"${NODE_ARGS[@]}"}
}
