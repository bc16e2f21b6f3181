"""What a flight measured: metrics and pass criteria (:mod:`.metrics`), and the
report with its figures from a bag (:mod:`.report`, ``bag_report``)."""
