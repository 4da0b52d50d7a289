# Sourced first by each study's run.sh: strict mode; `here`, the study's folder; `root`, the
# repository; `bin`, the binary (the script's first argument, else target/release/metaprl);
# `tmp`, a temporary folder removed on exit.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../../.." && pwd)
bin=${1:-$root/target/release/metaprl}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
