set terminal pngcairo size 1200,900 font 'Sans,11'
set output 'docs/figures/regime-turn1.5-trajectories.png'
set title "Flight paths of the deterministic policies from (45, 0), 12 start headings\n{/*0.8 radar off while flying, so whole paths show}"
set xlabel 'x (nmi east)'
set ylabel 'y (nmi north)'
set size ratio -1
set xrange [-5:*]
set yrange [*:*]
set grid
set key outside right top
set object 1 circle at 20,0 size 6.44 front fs empty border lc rgb 'red' lw 2
set object 2 circle at 20,0 size 0.5 fillstyle solid fc rgb 'red' front
set label 1 'radar: p_d = 1%/step at scale 9' at 20,-7.64 center front tc rgb 'red' font ',9'
set object 3 circle at 45,0 size 0.6 fillstyle solid fc rgb 'black' front
set label 2 'start' at 45,0 left offset 1,1 front
set arrow from first 0,graph 0 to first 0,graph 1 nohead dt 2 lc rgb 'gray40'
set label 3 'x = 0 (the goal)' at first 0,graph 0.97 left offset 0.5,0 tc rgb 'gray30' font ',9'
plot for [i=0:11] 'docs/figures/regime-turn1.5-trajectories.png.dat' index i using 1:2 with lines lw 1.5 lc rgb '#ff7f0e' notitle, NaN with lines lw 2 lc rgb '#ff7f0e' title 'one-critic SAC, 1.5 deg/step, seed 5 (0.176)', for [i=12:23] 'docs/figures/regime-turn1.5-trajectories.png.dat' index i using 1:2 with lines lw 1.5 lc rgb '#1f77b4' notitle, NaN with lines lw 2 lc rgb '#1f77b4' title 'one-critic SAC, 1.5 deg/step, seed 1 (0.004)'
