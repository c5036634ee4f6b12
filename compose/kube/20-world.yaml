---
apiVersion: "batch/v1"
kind: "Job"
metadata:
  name: "zswarm-world"
  labels:
    "app.kubernetes.io/part-of": "zswarm"
    "zswarm/run": "kube100"
    "app.kubernetes.io/component": "world"
spec:
  backoffLimit: 2
  template:
    metadata:
      labels:
        "app.kubernetes.io/part-of": "zswarm"
        "zswarm/run": "kube100"
        "app.kubernetes.io/component": "world"
    spec:
      restartPolicy: "OnFailure"
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: "world"
          image: "zswarm-world:latest"
          imagePullPolicy: "IfNotPresent"
          args:
            - "--scenario"
            - "/etc/zswarm/scenario.json"
            - "--out"
            - "/runs/kube100"
          env:
            - name: "ZSWARM_RUN"
              value: "kube100"
            - name: "ZSWARM_CONNECT"
              value: "tcp/zswarm-router:7447"
          readinessProbe:
            exec:
              command:
                - "zswarm"
                - "health"
                - "--role"
                - "world"
                - "--timeout"
                - "5"
            initialDelaySeconds: 10
            periodSeconds: 10
            timeoutSeconds: 8
          volumeMounts:
            - name: "scenario"
              mountPath: "/etc/zswarm"
              readOnly: true
            - name: "runs"
              mountPath: "/runs"
          resources:
            requests:
              cpu: "1"
              memory: "1Gi"
            limits:
              memory: "2Gi"
      volumes:
        - name: "scenario"
          configMap:
            name: "zswarm-scenario"
        - name: "runs"
          emptyDir: {}
