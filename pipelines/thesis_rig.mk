# Thesis Chapter 6/7 test rig: build, reduce, virtual-rig records from the "real" rig
# (configs/thesis_rig_truth.yaml), identify, diagnose, balance, synth PD and H-infinity,
# closed-loop impulse and sweep tests, run-downs.
TR := $(RESULTS)/thesis_rig
TRUTH := configs/thesis_rig_truth.yaml
REC := $(TR)/records
BAL_RECS := $(REC)/balance_asis.h5 $(REC)/balance_trial_R5.h5 $(REC)/balance_trial_R9.h5 \
            $(REC)/balance_slowroll.h5
# identification at two bias currents (3 A, the model's, and 2 A): kn ~ ib^2, ki ~ ib
# separate the bearings from the structure (Table 6.3, eq. 5.12; docs/params.md)
ID_RECS := $(REC)/prbs_id.h5 $(REC)/prbs_id_2A.h5
DIAG_RECS := $(REC)/prbs_diag_3A.h5 $(REC)/prbs_diag_2A.h5
CL_RECS := $(REC)/impulse_pd.h5 $(REC)/impulse_hinf.h5 $(REC)/sweep_pd.h5 $(REC)/sweep_hinf.h5
TR_RECS := $(REC)/prbs.h5 $(REC)/impulse.h5 $(REC)/sweep.h5 $(BAL_RECS) $(ID_RECS) $(DIAG_RECS) \
           $(CL_RECS)

.PHONY: thesis_rig
TR_RUNDOWNS := $(TR)/rundown_none.h5 $(TR)/rundown_pd.h5 $(TR)/rundown_hinf.h5
TR_FIGS := $(TR)/prbs.png $(TR)/impulse.png $(TR)/sweep.png $(TR)/balance_trial_R5.png \
           $(TR)/pd.response.png $(TR)/hinf.response.png $(TR)/impulse_compare.png \
           $(TR)/sweep_compare.png $(TR_RUNDOWNS:.h5=_cascade.png)
TR_OUT := $(TR)/model.h5 $(TR)/campbell.png $(TR)/reduced.h5 $(TR_RECS) $(TR)/balance.h5 \
          $(TR)/identified.h5 $(TR)/diagnosed.h5 $(TR)/pd.h5 $(TR)/hinf.h5 $(TR_RUNDOWNS) \
          $(TR)/metrics.json $(TR_FIGS)
thesis_rig: $(TR_OUT)

$(TR)/model.h5: configs/thesis_rig.yaml | $(STAMP)
	@mkdir -p $(TR)
	set -o pipefail; $(ROTOR) build $< -o $@ --json | tail -n 1 > $(TR)/build.json

$(TR)/campbell.png: $(TR)/model.h5
	$(ROTOR) figures $< -d $(TR)

$(TR)/reduced.h5: $(TR)/model.h5
	set -o pipefail; $(ROTOR) reduce $< -o $@ --json | tail -n 1 > $(TR)/reduce.json

# virtual-rig records (Sections 6.3, 6.5, 7.3.1); every random signal has its seed
$(REC)/prbs.h5: $(TRUTH) | $(STAMP)
	$(ROTOR) measure $< --test prbs --seed 1 --duration 2 -o $@
$(REC)/impulse.h5: $(TRUTH) | $(STAMP)
	$(ROTOR) measure $< --test impulse --seed 2 -o $@
$(REC)/sweep.h5: $(TRUTH) | $(STAMP)
	$(ROTOR) measure $< --test sweep --seed 3 --dwell 0.5 -o $@
# identification and diagnosis records: small PRBS amplitudes keep the nonlinear bearing in
# its linear range (at the default 0.2 A it alone leaves 10-20 % NRMSE against any linear
# model); the 400 Hz PRBS clock divides the 4 kHz record rate
$(REC)/prbs_id.h5: $(TRUTH) | $(STAMP)
	$(ROTOR) measure $< --test prbs --seed 21 --duration 2 --amplitude 0.02 \
	  --sample-rate 4000 --control-rate 8000 -o $@
$(REC)/prbs_id_2A.h5: $(TRUTH) | $(STAMP)
	$(ROTOR) measure $< --test prbs --seed 24 --duration 2 --amplitude 0.02 \
	  --sample-rate 4000 --control-rate 8000 --bias-current 2 -o $@
$(REC)/prbs_diag_3A.h5: $(TRUTH) | $(STAMP)
	$(ROTOR) measure $< --test prbs --seed 22 --duration 1.5 --amplitude 0.05 \
	  --sample-rate 2000 -o $@
$(REC)/prbs_diag_2A.h5: $(TRUTH) | $(STAMP)
	$(ROTOR) measure $< --test prbs --seed 23 --duration 1.5 --amplitude 0.05 \
	  --sample-rate 2000 --bias-current 2 -o $@
# balance trials at 39 Hz (Figure 6.14) and a slow roll for the run-out
$(REC)/balance_asis.h5: $(TRUTH) | $(STAMP)
	$(ROTOR) measure $< --test balance --speed 39 --seed 11 -o $@
$(REC)/balance_trial_R5.h5: $(TRUTH) | $(STAMP)
	$(ROTOR) measure $< --test balance --speed 39 --seed 12 --trial-mass 0.002 \
	  --trial-radius 0.04 --trial-angle 0 --trial-plane R5 -o $@
$(REC)/balance_trial_R9.h5: $(TRUTH) | $(STAMP)
	$(ROTOR) measure $< --test balance --speed 39 --seed 13 --trial-mass 0.002 \
	  --trial-radius 0.04 --trial-angle 90 --trial-plane R9 -o $@
$(REC)/balance_slowroll.h5: $(TRUTH) | $(STAMP)
	$(ROTOR) measure $< --test balance --speed 3 --seed 14 -o $@

# record figures: Figure 6.6, 7.9/7.10, 7.12/7.13, 6.14
$(TR)/%.png: $(REC)/%.h5
	$(ROTOR) figures $< -d $(TR)

# identification (Section 6.3) and diagnosis of what is left
$(TR)/identified.h5: $(TR)/model.h5 $(ID_RECS) configs/thesis_rig_params.yaml
	set -o pipefail; $(ROTOR) identify $< $(ID_RECS) --params configs/thesis_rig_params.yaml \
	  -o $@ --json | tail -n 1 > $(TR)/identify.json
$(TR)/diagnosed.h5: $(TR)/identified.h5 $(DIAG_RECS)
	set -o pipefail; $(ROTOR) diagnose $< $(DIAG_RECS) -o $@ --json \
	  | tail -n 1 > $(TR)/diagnose.json

# the thesis's tests in closed loop (Section 7.3.3-7.3.4), compared with open loop
$(REC)/impulse_%.h5: $(TRUTH) $(TR)/%.h5
	$(ROTOR) measure $< --test impulse --seed 2 --controller $(TR)/$*.h5 -o $@
$(REC)/sweep_%.h5: $(TRUTH) $(TR)/%.h5
	$(ROTOR) measure $< --test sweep --seed 3 --dwell 0.5 --controller $(TR)/$*.h5 -o $@
$(TR)/impulse_compare.png: $(REC)/impulse.h5 $(REC)/impulse_pd.h5 $(REC)/impulse_hinf.h5
	$(ROTOR) compare $^ --labels none,pd,hinf -o $@
$(TR)/sweep_compare.png: $(REC)/sweep.h5 $(REC)/sweep_pd.h5 $(REC)/sweep_hinf.h5
	$(ROTOR) compare $^ --labels none,pd,hinf -o $@

# controller figures: Figure 7.7 and the predicted unbalance response (7.20, 7.27)
$(TR)/%.response.png: $(TR)/%.h5
	$(ROTOR) figures $< -d $(TR)

$(TR)/balance.h5: $(BAL_RECS) $(TR)/model.h5
	set -o pipefail; $(ROTOR) balance $(BAL_RECS) --model $(TR)/model.h5 -o $@ --json \
	  | tail -n 1 > $(TR)/balance.json

# controllers designed on the diagnosed model (Section 7.2): the identified model with the
# effects diagnose found (sensor scale, actuator lag/delay, ...) and re-identified with them
# with the thesis's own design values: Table 7.1's PD gains and Table 7.3's weights (other
# rigs get gains and weights derived from their plant)
TR_WEIGHTS := configs/thesis_rig_weights.yaml
$(TR)/pd.h5: $(TR)/diagnosed.h5
	set -o pipefail; $(ROTOR) synth pd $< --kp "10 N/mm" --kd "0.012 N s/mm" \
	  --derivative-corner-hz "1650 rad/s" -o $@ --json | tail -n 1 > $(TR)/pd.json
$(TR)/hinf.h5: $(TR)/diagnosed.h5 $(TR_WEIGHTS)
	set -o pipefail; $(ROTOR) synth hinf $< --weights $(TR_WEIGHTS) -o $@ --json \
	  | tail -n 1 > $(TR)/hinf.json

# run-downs (Section 7.3) on the "real" rig: spin up to 150 Hz or touchdown, then coast
# down; the same unbalance (the truth's, scaled until the uncontrolled rotor touches down:
# calibrated once, in the uncontrolled run, and reused by the controlled ones)
$(TR)/rundown_none.h5: $(TR)/diagnosed.h5 $(TRUTH)
	set -o pipefail; $(ROTOR) rundown $< --truth $(TRUTH) -o $@ --json \
	  | tail -n 1 > $(TR)/rundown_none.json
$(TR)/rundown_%.h5: $(TR)/diagnosed.h5 $(TR)/%.h5 $(TR)/rundown_none.h5 $(TRUTH)
	set -o pipefail; $(ROTOR) rundown $< --truth $(TRUTH) --controller $(TR)/$*.h5 -o $@ \
	  --calibration $(TR)/rundown_none.h5 --json | tail -n 1 > $(TR)/rundown_$*.json

$(TR)/metrics.json: $(filter %.h5,$(TR_OUT))
	$(ROTOR) metrics $(TR)

# run-down analysis (cascade with order lines, 1x Bode and polar, orbits with the clearance)
$(TR)/rundown_%_cascade.png: $(TR)/rundown_%.h5 $(TR)/model.h5
	$(ROTOR) figures $< -d $(TR) --model $(TR)/model.h5
