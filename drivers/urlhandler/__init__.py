"""URL handlers, one module per scheme, found by name as pyserial finds `protocol_<name>`.

`drivers.sources.open_source("lms+socket://host:4001")` imports
`drivers.urlhandler.lms_socket` (the scheme with every character that is not a letter or a digit
made `_`) and calls its `open_url(target, query)`, a context manager yielding an iterator of
`ScanBlock`s. A new scheme is a new module here; there is no table to edit.
"""
