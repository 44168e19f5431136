"""Hardware abstraction layer: interfaces, records, errors and backends."""
