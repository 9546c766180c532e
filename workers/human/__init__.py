"""Human driving data: the drive record, CSV import/export, the synthetic driver, experts."""
