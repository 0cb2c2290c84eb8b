#!/usr/bin/env bash
# Builds the browser lab into web/dist: npm packages (scripts/web-deps.sh: uPlot; wasm-opt from
# binaryen@132), the sea-wasm crate for wasm32 with the `wasm` profile (twice: features lab ->
# pkg/, tools -> pkg-tools/), wasm-bindgen --target web, optional wasm-opt, then copies the static
# files. Downloads nothing but from crates.io and npm. Computes nothing: the wasm-vs-native
# goldens are a test step (scripts/test-web.sh).
#
#   bash scripts/build-web.sh            # build
#   SEA_WASM_OPT=0 bash scripts/build-web.sh   # skip wasm-opt
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
WEB=$ROOT/web
DIST=$WEB/dist
export PATH="$HOME/.cargo/bin:$PATH"

step() { printf '\n== %s\n' "$*"; }

step "npm packages (web/)"
bash "$ROOT/scripts/web-deps.sh"

step "wasm32 target and wasm-bindgen-cli (the version crates/wasm pins)"
bash "$ROOT/scripts/wasm-tools.sh"
wasm-bindgen --version

TARGET_DIR=$(cargo metadata --format-version 1 --no-deps | node -e 'let s="";process.stdin.on("data",d=>s+=d).on("end",()=>console.log(JSON.parse(s).target_directory))')
WASM=$TARGET_DIR/wasm32-unknown-unknown/wasm/sea_wasm.wasm
rm -rf "$DIST"
mkdir -p "$DIST/pkg" "$DIST/pkg-tools" "$DIST/vendor"

# One crate, two modules: feature `lab` -> web/dist/pkg (the first download), feature `tools`
# (Design, Identification, Robustness views) -> web/dist/pkg-tools (imported lazily by the page).
# Cargo writes both to the same path, so each is bound right after its build.
for mod in lab tools; do
  out=$DIST/pkg; [ "$mod" = tools ] && out=$DIST/pkg-tools
  step "cargo build -p sea-wasm --target wasm32-unknown-unknown --profile wasm --no-default-features --features $mod"
  cargo build -p sea-wasm --target wasm32-unknown-unknown --profile wasm --no-default-features --features "$mod"
  step "wasm-bindgen --target web -> ${out#"$ROOT/"}"
  wasm-bindgen --target web --no-typescript --out-dir "$out" "$WASM"
  if [ "${SEA_WASM_OPT:-1}" != "0" ]; then
    step "wasm-opt -Oz (binaryen@132 from npm; never Debian's)"
    OPT=$WEB/node_modules/.bin/wasm-opt
    "$OPT" --version
    "$OPT" -Oz --enable-bulk-memory --enable-nontrapping-float-to-int --enable-sign-ext --enable-mutable-globals \
      "$out/sea_wasm_bg.wasm" -o "$out/sea_wasm_bg.opt.wasm"
    mv "$out/sea_wasm_bg.opt.wasm" "$out/sea_wasm_bg.wasm"
  fi
done

step "static files"
cp -r "$WEB/src/." "$DIST/"
cp "$WEB/node_modules/uplot/dist/uPlot.esm.js" "$WEB/node_modules/uplot/dist/uPlot.min.css" "$DIST/vendor/"
cp "$WEB/node_modules/uplot/LICENSE" "$DIST/vendor/uPlot.LICENSE" 2>/dev/null || true

RAW=$(wc -c < "$DIST/pkg/sea_wasm_bg.wasm")
GZ=$(gzip -9 -c "$DIST/pkg/sea_wasm_bg.wasm" | wc -c)
TRAW=$(wc -c < "$DIST/pkg-tools/sea_wasm_bg.wasm")
TGZ=$(gzip -9 -c "$DIST/pkg-tools/sea_wasm_bg.wasm" | wc -c)
ALLGZ=$(cd "$DIST" && find . -type f \( -name '*.js' -o -name '*.wasm' -o -name '*.css' -o -name '*.html' -o -name '*.svg' -o -name '*.webmanifest' \) -print0 | xargs -0 cat | gzip -9 | wc -c)
step "done: web/dist"
echo "wasm (lab, pkg/): $RAW bytes, $GZ bytes gzip -9; tools (pkg-tools/): $TRAW bytes, $TGZ bytes gzip -9"
echo "whole page (js+wasm+css+html, concatenated): $ALLGZ bytes gzip -9"
