"""Sources of plant FMUs made by tools other than gibcosim's exporter (built at test time)."""
