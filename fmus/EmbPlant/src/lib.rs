//! `EmbPlant` (`.so`, `.dll`): the EMB virtual test bench behind the FMI 2.0 Co-Simulation API.
// FMI names the library after the modelIdentifier, which is not snake case.
#![allow(non_snake_case)]

fmi2::export_fmi2!(plant_fmu::PlantFmu);
