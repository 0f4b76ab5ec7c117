#!/usr/bin/env bash
# Put poppy-coach on a Poppy board (Raspberry Pi class, 64-bit Debian/Raspberry Pi OS), as a
# systemd service started at boot. Run from a checkout of the repository, as root:
#
#   sudo scripts/install.sh            # install, enable and start
#   sudo scripts/install.sh --no-start # install and enable only (edit the config first)
#   scripts/install.sh --dry-run       # print what it would do
#
# What it does: Debian packages (python3-venv, espeak-ng), a system user "poppy-coach" in the
# dialout (motor bus), gpio (button) and audio (speaker) groups, a copy of the code in
# /opt/poppy-coach/src with its virtualenv /opt/poppy-coach/venv, the configuration
# /etc/poppy-coach/config.toml (kept if it exists), the unit poppy-coach.service, enabled.
# Running it again upgrades the code and keeps the configuration and the records.
set -euo pipefail

PREFIX=/opt/poppy-coach
SERVICE_USER=poppy-coach
CONFIG_DIR=/etc/poppy-coach
EXTRAS=robot,link,button,report
START=1
DRY_RUN=0
SOURCE="$(cd "$(dirname "$0")/.." && pwd)"

usage() { sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'; exit "${1:-0}"; }
while [ $# -gt 0 ]; do
  case "$1" in
    --prefix) PREFIX="$2"; shift 2 ;;
    --user) SERVICE_USER="$2"; shift 2 ;;
    --no-start) START=0; shift ;;
    --dry-run) DRY_RUN=1; shift ;;
    -h|--help) usage 0 ;;
    *) echo "install.sh: unknown option $1" >&2; usage 2 ;;
  esac
done

run() {  # print each step; run it unless --dry-run
  echo "+ $*"
  if [ "$DRY_RUN" = 0 ]; then "$@"; fi
}

if [ "$DRY_RUN" = 0 ] && [ "$(id -u)" != 0 ]; then
  echo "install.sh: run as root (sudo $0)" >&2
  exit 1
fi

# 1. System packages: Python's venv, and the offline voice.
if command -v apt-get >/dev/null; then
  run apt-get install -y --no-install-recommends python3-venv python3-pip espeak-ng
fi

# 2. The service user, in the groups of the hardware it drives.
if ! id "$SERVICE_USER" >/dev/null 2>&1; then
  run useradd --system --user-group --home-dir /var/lib/poppy-coach --no-create-home \
    --shell /usr/sbin/nologin "$SERVICE_USER"
fi
for group in dialout gpio audio; do
  # The unit names all three (SupplementaryGroups); a missing one would stop it starting.
  # Raspberry Pi OS has them; elsewhere /dev/gpiochip* also needs a udev rule for gpio.
  getent group "$group" >/dev/null || run groupadd --system "$group"
  run usermod -a -G "$group" "$SERVICE_USER"
done

# 3. The code and its virtualenv. The models and motions live beside the code (paths.py),
#    and moves taught on the robot are written to motions/, so the service user owns it.
run mkdir -p "$PREFIX/src"
run tar -C "$SOURCE" --exclude=.git --exclude=.venv --exclude='*.egg-info' \
  --exclude=__pycache__ -cf "$PREFIX/src.tar" .
run tar -C "$PREFIX/src" -xf "$PREFIX/src.tar"
run rm -f "$PREFIX/src.tar"
[ -d "$PREFIX/venv" ] || run python3 -m venv "$PREFIX/venv"
run "$PREFIX/venv/bin/pip" install --quiet --upgrade pip
run "$PREFIX/venv/bin/pip" install --quiet -e "$PREFIX/src[$EXTRAS]"
if [ -e /dev/gpiochip0 ]; then
  # gpiozero's pin library for the board (Raspberry Pi 5 needs lgpio); optional.
  run "$PREFIX/venv/bin/pip" install --quiet lgpio || echo "note: lgpio not installed"
fi
run mkdir -p "$PREFIX/src/motions"
run chown -R "$SERVICE_USER:$SERVICE_USER" "$PREFIX/src/motions"

# 4. The configuration: every key with its default, to edit (kept when it exists).
run mkdir -p "$CONFIG_DIR"
if [ ! -e "$CONFIG_DIR/config.toml" ]; then
  echo "+ poppy-coach config > $CONFIG_DIR/config.toml"
  if [ "$DRY_RUN" = 0 ]; then
    POPPY_COACH_CONFIG= "$PREFIX/venv/bin/poppy-coach" config > "$CONFIG_DIR/config.toml.new"
    mv "$CONFIG_DIR/config.toml.new" "$CONFIG_DIR/config.toml"
  fi
fi
echo "+ poppy-coach config --config $CONFIG_DIR/config.toml  (check)"
if [ "$DRY_RUN" = 0 ]; then
  "$PREFIX/venv/bin/poppy-coach" config --config "$CONFIG_DIR/config.toml" >/dev/null
fi

# 5. The unit, with this prefix and user.
UNIT=/etc/systemd/system/poppy-coach.service
echo "+ install systemd/poppy-coach.service -> $UNIT"
if [ "$DRY_RUN" = 0 ]; then
  sed -e "s#/opt/poppy-coach#$PREFIX#g" \
      -e "s#^User=.*#User=$SERVICE_USER#" -e "s#^Group=.*#Group=$SERVICE_USER#" \
      "$SOURCE/systemd/poppy-coach.service" > "$UNIT.new"
  mv "$UNIT.new" "$UNIT"
fi
if [ -d /run/systemd/system ]; then
  run systemctl daemon-reload
  run systemctl enable poppy-coach.service
  if [ "$START" = 1 ]; then
    run systemctl restart poppy-coach.service
  fi
  echo "installed: systemctl status poppy-coach; journalctl -u poppy-coach -f"
else
  echo "installed; systemd is not running here: start it with 'systemctl start poppy-coach'"
fi
