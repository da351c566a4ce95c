# Thesis Chapter 6 test rig: build; later stages are added as they land.
TR := $(RESULTS)/thesis_rig

.PHONY: thesis_rig
thesis_rig: $(TR)/model.h5 $(TR)/campbell.png $(TR)/metrics.json

$(TR)/model.h5: configs/thesis_rig.yaml | $(STAMP)
	@mkdir -p $(TR)
	set -o pipefail; $(ROTOR) build $< -o $@ --json | tail -n 1 > $(TR)/build.json

$(TR)/campbell.png: $(TR)/model.h5
	$(ROTOR) figures $< -d $(TR)

$(TR)/metrics.json: $(TR)/model.h5
	$(ROTOR) metrics $(TR)
