# Sourced by the ensure-*.sh scripts (set NAME first): apt-get as root or through sudo -n (CI runs
# as root), and what happens when something cannot be had: in CI (CI set, as .ci/run does) that
# is a failure; elsewhere a warning, and the tests that need it skip and say why.

as_root() {
  if [ "$(id -u)" -eq 0 ]; then "$@"
  elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then sudo -n "$@"
  else echo "$NAME: need root (or sudo -n) to run: $*" >&2; return 1
  fi
}

apt_install() {
  command -v apt-get >/dev/null 2>&1 || { echo "$NAME: there is no apt-get" >&2; return 1; }
  echo "$NAME: installing $* with apt-get" >&2
  as_root apt-get update -qq &&
    as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "$@"
}

give_up() {
  echo "$NAME: $*" >&2
  case "${CI:-}" in
    ""|0|false|no) echo "$NAME: outside CI the tests that need it will skip" >&2; exit 0 ;;
    *) exit 1 ;;
  esac
}
