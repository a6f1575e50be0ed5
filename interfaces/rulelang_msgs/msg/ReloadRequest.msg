# Ask the dispatcher to load a new deployment bundle (see `rulelang deploy`).
# Bundle folder; empty: the folder the dispatcher was started with.
string path
# Echoed in the ReloadResult so a caller can match its answer.
string request_id
# Authentication (docs/security.md): the signing key's id, the requester's wall-clock time in
# nanoseconds since the epoch (against replay: newer than its last request, inside the
# dispatcher's window), and the Ed25519 signature over every other field.
string key_id
int64 stamp_ns
uint8[] signature
