"""BOP interop: export scans and runs as BOP datasets and result CSVs."""
