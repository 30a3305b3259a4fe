# Sourced by the tool scripts (firmware_tools.sh, aravis_tools.sh): apt-get what is missing.
#   apt_install SCRIPT SIZE PACKAGE...   e.g. apt_install firmware_tools.sh 'about 40 MB' gcc make
# As root with apt-get it installs the packages; otherwise it says how (`say` is the caller's).
apt_install() {
  local script="$1" size="$2"
  shift 2
  [ $# -gt 0 ] || return 0
  say "missing: $*"
  if [ "$(id -u)" -ne 0 ]; then
    say "not root: run 'sudo bash scripts/$script' (or apt-get install -y $*)"
  elif ! command -v apt-get >/dev/null; then
    say "no apt-get on this system: install $* with its package manager"
  else
    say "apt-get install -y $* ($size)"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq || say "apt-get update failed"
    apt-get install -y --no-install-recommends "$@" || say "apt-get install failed"
  fi
}
