//! `EmbPlant.so`: the EMB virtual test bench behind the FMI 2.0 Co-Simulation API.

fmi2_glue::export_fmi2!(emb_plant::fmu::PlantFmu);
