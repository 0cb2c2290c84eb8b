# Sourced by run-lab.sh and run-scale.sh: what both do before they start processes.

# SEA_OPERATOR_TOKEN (printed by the caller) and SEA_GATEWAY_TOKEN (never printed), each random
# unless already set, exported for the processes started after.
sea_tokens() {
  if [[ -z "${SEA_OPERATOR_TOKEN:-}" ]]; then
    SEA_OPERATOR_TOKEN="$(od -An -tx1 -N16 /dev/urandom | tr -d ' \n')"
  fi
  export SEA_OPERATOR_TOKEN
  if [[ -z "${SEA_GATEWAY_TOKEN:-}" ]]; then
    SEA_GATEWAY_TOKEN="$(od -An -tx1 -N16 /dev/urandom | tr -d ' \n')"
  fi
  export SEA_GATEWAY_TOKEN
}

# Builds sea-server and sea-gateway with cargo profile $PROFILE; sets BIN to their directory.
sea_build() {
  echo "building sea-server and sea-gateway ($PROFILE)..." >&2
  cargo build --profile "$PROFILE" -p sea-server -p sea-gateway --bin sea-server --bin sea-gateway >&2
  BIN="target/$PROFILE"
  [[ "$PROFILE" == "dev" ]] && BIN="target/debug"
  return 0
}
