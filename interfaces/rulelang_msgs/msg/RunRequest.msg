# Ask the dispatcher to run a net (RoboGraph's "PN execution" message).
# Name of the net, as in the bundle's manifest.
string net
# Who asks. Owner and priority decide who may kill the instance later (paper, section 4.2).
# A dispatcher with a policy ignores what a request says here: it fills both from the policy
# entry of the signing key (and logs the request so).
string owner
int32 priority
# serial: wait until the owner's previous run of this net ends; parallel (or empty): start now.
string mode
# Start data of the run: a JSON object {input name: value}; empty means {}.
string args_json
# Authentication (docs/security.md): the signing key's id, the requester's wall-clock time in
# nanoseconds since the epoch (against replay: newer than its last request, inside the
# dispatcher's window), and the Ed25519 signature over every other field.
string key_id
int64 stamp_ns
uint8[] signature
