#!/usr/bin/env bash
# Creates (or extends) an SROS2-layout DDS Security keystore with openssl only,
# for adaptive_sph_node and its clients, since `ros2 security` needs ROS.
#
#   scripts/make_keystore.sh KEYSTORE [options]
#
# Options (each may repeat where it says so):
#   --node ENCLAVE        enclave of the node (default /adaptive_sph)
#   --node-fqn NAME       the node's fully qualified name, which its topic and
#                         service names derive from (default /adaptive_sph;
#                         with `-r __ns:=/lab` it is /lab/adaptive_sph)
#   --node-topic pub:T|sub:T   an extra DDS topic (or glob) the node may
#                         publish or subscribe, e.g. pub:rt/cloud after a remap
#   --client ENCLAVE      add a client enclave (repeat for several clients)
#   --allow LIST          what the last --client may do, comma separated
#                         (default all):
#                           cloud       subscribe ~/particles
#                           state       subscribe ~/particle_count,
#                                       ~/kernel_radius, ~/stiffness,
#                                       ~/kinetic_energy, ~/state,
#                                       ~/tools/*/wrench, ~/tools/*/state,
#                                       /tf, /diagnostics,
#                                       /rosout, /parameter_events
#                           tools       publish ~/tools/*/pose
#                           params      call get/list/describe/get_parameter_types
#                           set_params  call set_parameters(_atomically)
#                           reset       call ~/reset
#                           all         everything above
#                           pub:T, sub:T  a raw DDS topic name or glob
#   --domain N|MIN-MAX    the domain(s) the grants are for (default
#                         $ROS_DOMAIN_ID or 0)
#   --days N              validity of the certificates and grants (default 3650)
#   --governance FILE     sign this governance XML instead of the default one
#                         (authentication required; discovery, liveliness and
#                         every topic's submessages, payload included,
#                         encrypted (AES-GCM); RTPS messages signed). The
#                         payload-only layer (data_protection_kind) is NONE:
#                         with ENCRYPT there, rustdds 0.15.1 fails to decrypt
#                         every cloud sample (ring `Unspecified`, measured on
#                         a 6 kB cloud) while small messages pass.
#
# Layout (as `ros2 security create_keystore` / `create_enclave` make it):
#   KEYSTORE/private/ca.key.pem            the CA key (keep it secret)
#   KEYSTORE/public/ca.cert.pem            the CA (identity and permissions)
#   KEYSTORE/enclaves/governance.{xml,p7s}
#   KEYSTORE/enclaves/<enclave>/{cert.pem,key.pem,identity_ca.cert.pem,
#       permissions_ca.cert.pem,governance.p7s,permissions.xml,permissions.p7s}
# One CA (ECDSA prime256v1) signs identities and documents, like SROS2. The
# CA is created once and reused when the script runs again on the keystore;
# an enclave that exists is recreated.
set -euo pipefail

usage() { sed -n '2,45p' "$0" | sed 's/^# \{0,1\}//'; exit "${1:-0}"; }
[ $# -ge 1 ] || usage 2
case "$1" in -h|--help) usage 0 ;; esac
KS="$1"; shift
NODE=/adaptive_sph
FQN=/adaptive_sph
DOMAIN="${ROS_DOMAIN_ID:-0}"
DAYS=3650
GOV=""
NODE_EXTRA=()
CLIENTS=()
ALLOWS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --node) NODE="$2"; shift 2 ;;
    --node-fqn) FQN="$2"; shift 2 ;;
    --node-topic) NODE_EXTRA+=("$2"); shift 2 ;;
    --client) CLIENTS+=("$2"); ALLOWS+=("all"); shift 2 ;;
    --allow)
      [ ${#CLIENTS[@]} -gt 0 ] || { echo "--allow must follow a --client" >&2; exit 2; }
      ALLOWS[${#ALLOWS[@]}-1]="$2"; shift 2 ;;
    --domain) DOMAIN="$2"; shift 2 ;;
    --days) DAYS="$2"; shift 2 ;;
    --governance) GOV="$2"; shift 2 ;;
    -h|--help) usage 0 ;;
    *) echo "unknown option $1" >&2; usage 2 ;;
  esac
done

command -v openssl >/dev/null || { echo "openssl not found" >&2; exit 1; }
check_enclave() {
  [[ "$1" =~ ^(/[A-Za-z_][A-Za-z0-9_]*)+$ ]] || {
    echo "enclave '$1' must look like /name or /ns/name (letters, digits, _)" >&2; exit 2; }
}
check_enclave "$NODE"
for c in "${CLIENTS[@]}"; do check_enclave "$c"; done
[[ "$FQN" =~ ^(/[A-Za-z_][A-Za-z0-9_]*)+$ ]] || { echo "--node-fqn '$FQN' is not a node name" >&2; exit 2; }
if [[ "$DOMAIN" =~ ^([0-9]+)-([0-9]+)$ ]] && [ "${BASH_REMATCH[1]}" -le "${BASH_REMATCH[2]}" ] \
   && [ "${BASH_REMATCH[2]}" -le 232 ]; then
  DOMAINS="<id_range><min>${BASH_REMATCH[1]}</min><max>${BASH_REMATCH[2]}</max></id_range>"
elif [[ "$DOMAIN" =~ ^[0-9]+$ ]] && [ "$DOMAIN" -le 232 ]; then
  DOMAINS="<id>$DOMAIN</id>"
else
  echo "--domain must be N or MIN-MAX within 0..232" >&2; exit 2
fi

mkdir -p "$KS/private" "$KS/public" "$KS/enclaves"
KS="$(cd "$KS" && pwd)"
umask 077
CA_KEY="$KS/private/ca.key.pem"
CA_CERT="$KS/public/ca.cert.pem"
if [ ! -f "$CA_KEY" ] || [ ! -f "$CA_CERT" ]; then
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:prime256v1 -out "$CA_KEY" 2>/dev/null
  openssl req -new -x509 -sha256 -key "$CA_KEY" -out "$CA_CERT" -days "$DAYS" \
    -subj "/CN=sros2testCA" -addext "basicConstraints=critical,CA:TRUE" 2>/dev/null
  echo "created CA $CA_CERT"
fi
ln -sf ca.cert.pem "$KS/public/identity_ca.cert.pem"
ln -sf ca.cert.pem "$KS/public/permissions_ca.cert.pem"
ln -sf ca.key.pem "$KS/private/identity_ca.key.pem"
ln -sf ca.key.pem "$KS/private/permissions_ca.key.pem"

sign() { # in.xml out.p7s
  openssl smime -sign -text -in "$1" -out "$2" -signer "$CA_CERT" -inkey "$CA_KEY" 2>/dev/null
}

# ---- governance ----
if [ -n "$GOV" ]; then
  cp "$GOV" "$KS/enclaves/governance.xml"
else
  cat > "$KS/enclaves/governance.xml" <<'EOF'
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>0</min><max>232</max></id_range></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>SIGN</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>NONE</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
EOF
fi
sign "$KS/enclaves/governance.xml" "$KS/enclaves/governance.p7s"

# ---- topic lists (DDS names: rt/ topics, rq/..Request and rr/..Reply services) ----
F="${FQN}"
F="${F#/}"
srv_pub() { for s in "$@"; do echo "pub:rq/$F/${s}Request"; echo "sub:rr/$F/${s}Reply"; done; }
grants_for() { # capability -> lines pub:T / sub:T
  case "$1" in
    cloud) echo "sub:rt/$F/particles" ;;
    state)
      for t in particle_count kernel_radius stiffness kinetic_energy state 'tools/*/wrench' 'tools/*/state'; do
        echo "sub:rt/$F/$t"; done
      echo "sub:rt/tf"; echo "sub:rt/diagnostics"; echo "sub:rt/rosout"; echo "sub:rt/parameter_events" ;;
    tools) echo "pub:rt/$F/tools/*/pose" ;;
    params) srv_pub get_parameters get_parameter_types list_parameters describe_parameters ;;
    set_params) srv_pub set_parameters set_parameters_atomically ;;
    reset) srv_pub reset ;;
    all) for c in cloud state tools params set_params reset; do grants_for "$c"; done ;;
    pub:*|sub:*) echo "$1" ;;
    *) echo "unknown capability '$1' (cloud, state, tools, params, set_params, reset, all, pub:T, sub:T)" >&2; return 1 ;;
  esac
}
# Every ros2-client/rcl participant announces itself on ros_discovery_info and
# creates writers on /rosout and /parameter_events and a reader on /clock.
BASE=(pub:ros_discovery_info sub:ros_discovery_info pub:rt/rosout pub:rt/parameter_events sub:rt/clock)
node_grants() {
  printf '%s\n' "${BASE[@]}"
  for t in particles particle_count kernel_radius stiffness kinetic_energy state 'tools/*/wrench' 'tools/*/state'; do
    echo "pub:rt/$F/$t"; done
  echo "pub:rt/tf"; echo "pub:rt/diagnostics"; echo "sub:rt/$F/tools/*/pose"
  for s in get_parameters get_parameter_types list_parameters describe_parameters \
           set_parameters set_parameters_atomically reset; do
    echo "sub:rq/$F/${s}Request"; echo "pub:rr/$F/${s}Reply"; done
  [ ${#NODE_EXTRA[@]} -eq 0 ] || printf '%s\n' "${NODE_EXTRA[@]}"
}

# refuse an unknown capability before any enclave is written
for a in "${ALLOWS[@]}"; do
  IFS=',' read -ra caps <<<"$a"
  for c in "${caps[@]}"; do grants_for "$c" >/dev/null || exit 2; done
done

NOW="$(date -u +%Y-%m-%dT%H:%M:%S)"
END="$(date -u -d "+$DAYS days" +%Y-%m-%dT%H:%M:%S)"

make_enclave() { # enclave, then the grant lines on stdin
  local name="$1" dir="$KS/enclaves${1}" lines pubs subs
  lines="$(sort -u)"
  pubs="$(grep '^pub:' <<<"$lines" | sed 's/^pub://; s|.*|          <topic>&</topic>|' || true)"
  subs="$(grep '^sub:' <<<"$lines" | sed 's/^sub://; s|.*|          <topic>&</topic>|' || true)"
  rm -rf "$dir"; mkdir -p "$dir"
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:prime256v1 -out "$dir/key.pem" 2>/dev/null
  # `/` separates RDNs in -subj, so the enclave's slashes are escaped
  openssl req -new -sha256 -key "$dir/key.pem" -subj "/CN=${name//\//\\/}" -out "$dir/req.csr" 2>/dev/null
  openssl x509 -req -sha256 -in "$dir/req.csr" -CA "$CA_CERT" -CAkey "$CA_KEY" \
    -set_serial "0x$(openssl rand -hex 8)" -days "$DAYS" -out "$dir/cert.pem" 2>/dev/null
  rm -f "$dir/req.csr"
  cp "$CA_CERT" "$dir/identity_ca.cert.pem"
  cp "$CA_CERT" "$dir/permissions_ca.cert.pem"
  cp "$KS/enclaves/governance.p7s" "$dir/governance.p7s"
  {
    echo '<?xml version="1.0" encoding="UTF-8"?>'
    echo '<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"'
    echo '     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">'
    echo '  <permissions>'
    echo "    <grant name=\"$name\">"
    echo "      <subject_name>CN=$name</subject_name>"
    echo "      <validity><not_before>$NOW</not_before><not_after>$END</not_after></validity>"
    echo '      <allow_rule>'
    echo "        <domains>$DOMAINS</domains>"
    if [ -n "$pubs" ]; then echo '        <publish><topics>'; echo "$pubs"; echo '        </topics></publish>'; fi
    if [ -n "$subs" ]; then echo '        <subscribe><topics>'; echo "$subs"; echo '        </topics></subscribe>'; fi
    echo '      </allow_rule>'
    echo '      <default>DENY</default>'
    echo '    </grant>'
    echo '  </permissions>'
    echo '</dds>'
  } > "$dir/permissions.xml"
  sign "$dir/permissions.xml" "$dir/permissions.p7s"
  echo "created enclave $name in $dir"
}

node_grants | make_enclave "$NODE"
for i in "${!CLIENTS[@]}"; do
  {
    printf '%s\n' "${BASE[@]}"
    IFS=',' read -ra caps <<<"${ALLOWS[$i]}"
    for c in "${caps[@]}"; do grants_for "$c"; done
  } | make_enclave "${CLIENTS[$i]}"
done
