"""Stand-ins for the hardware libraries: objects with the real libraries' names, signatures and
return conventions, behind which a simulated device answers (with faults to inject), so the drivers
run and are tested without hardware."""
