# Ask the dispatcher to load a new deployment bundle (see `rulelang deploy`).
# Bundle folder; empty: the folder the dispatcher was started with.
string path
# Echoed in the ReloadResult so a caller can match its answer.
string request_id
