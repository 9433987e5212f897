# Sourced by the checks that use the Foxglove WebSocket client (check_live.sh, check_teleop.sh):
# installs the pinned client (tools/foxglove/package-lock.json) once, and gives `free_port`.
foxglove_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
if [ ! -d "$foxglove_dir/node_modules/@foxglove/ws-protocol" ]; then
  (cd "$foxglove_dir" && npm ci --silent --no-audit --no-fund)
fi
free_port() {
  python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'
}
