#!/usr/bin/env bash
# The studio's end-to-end entry point (CI: after `apt-get install -y chromium` and `npm ci`).
# Builds the front end, checks that the committed web/dist matches it (cargo embeds web/dist,
# so a stale copy would ship old code), builds the `octex` binary and runs the browser tests.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -d node_modules ] || npm ci
npm run build
if [ -n "$(git status --porcelain -- dist)" ]; then
  git status --short -- dist
  echo "error: web/dist is out of date with web/src: commit the rebuilt web/dist" >&2
  exit 1
fi
(cd .. && cargo build -p octex-cli)
node e2e/run.mjs
node e2e/demo.mjs
node e2e/studio.mjs
# octex export's real client: the exported GLB in three.js against octex render --uv.
node e2e/export.mjs
