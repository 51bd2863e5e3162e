"""The static SASS counter of benchmarks/sass_static.py on a hand-written listing."""

from benchmarks.sass_static import _instructions, count_region, loops

#: nvdisasm -c style: a grid loop holding a step loop holding a stage loop; in the step
#: loop a chain of three global read-modify-writes, then a batch of two loads and stores
LISTING = """
.L_x_0:
        /*0000*/                   MOV R1, c[0x0][0x28] ;
.L_x_1:
        /*0010*/                   LDL R2, [R1+0x10] ;
.L_x_2:
        /*0020*/                   LDL R3, [R1+0x14] ;
        /*0030*/                   STL [R1+0x18], R3 ;
        /*0040*/              @!P0 BRA `(.L_x_2) ;
        /*0050*/                   LDG.E R4, desc[UR4][R10.64] ;
        /*0060*/                   FMNMX R4, R4, R5, !PT ;
        /*0070*/                   STG.E desc[UR4][R10.64], R4 ;
        /*0080*/                   LDG.E R6, desc[UR4][R12.64] ;
        /*0090*/                   STG.E desc[UR4][R12.64], R6 ;
        /*00a0*/                   LDG.E R7, desc[UR4][R14.64+0x4] ;
        /*00b0*/                   STG.E desc[UR4][R14.64+0x4], R7 ;
        /*00c0*/                   LDG.E R8, desc[UR4][R16.64] ;
        /*00d0*/                   LDG.E R9, desc[UR4][R18.64] ;
        /*00e0*/                   STG.E desc[UR4][R16.64], R8 ;
        /*00f0*/                   STG.E desc[UR4][R18.64], R9 ;
        /*0100*/              @!P1 BRA `(.L_x_1) ;
        /*0110*/              @!P2 BRA `(.L_x_0) ;
        /*0120*/                   EXIT ;
"""


def test_loops_nest_outermost_first():
    ins, labels = _instructions(LISTING)
    assert len(ins) == 19
    assert loops(ins, labels) == [(0x0, 0x110), (0x10, 0x100), (0x20, 0x40)]


def test_counts_and_rmw_chain():
    ins, _ = _instructions(LISTING)
    # a branch ends a chain (it may lead to another lane's block)
    listing = LISTING.replace("LDG.E R6", "BRA `(.L_x_9) ;\n        /*0081*/ LDG.E R6")
    ins2, _ = _instructions(listing)
    assert count_region(ins2, 0x10, 0x100)["longest_global_rmw_chain"] == 2
    stage = count_region(ins, 0x20, 0x40)
    assert (stage["LDL"], stage["STL"], stage["LDG"]) == (1, 1, 0)
    step = count_region(ins, 0x10, 0x100)
    assert (step["LDL"], step["STL"], step["LDG"], step["STG"]) == (2, 1, 5, 5)
    # three load-store pairs on one address each in a row; the batched pair is no chain
    assert step["longest_global_rmw_chain"] == 3
    # a region counts its own instructions only
    assert count_region(ins, 0x80, 0xB0)["longest_global_rmw_chain"] == 2
